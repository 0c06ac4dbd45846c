"""The durable, resumable result store of a batch directory.

Layout of ``out_dir``::

    out_dir/
      .lock                      flock held by the one driver writing the directory
      batch.json                 the batch that made the directory (see run_batch)
      records.sqlite             one row per run: the completion mark (SQLite, WAL mode)
      runs/<id[:2]>/<id>.parquet the run's time series (storage levels decimated, full)
      runs.parquet               summary table, rebuilt from records.sqlite

A run is committed in two steps: its series file (if any) is written atomically (a
temporary ``<name>.tmp-<uuid>`` in the same directory, fsync, ``os.replace``, fsync of the
directory), then its row, with the file's size and sha256, is inserted in one SQLite
transaction. A run killed at any point leaves either no row or a complete one; a stray
temporary file is removed by :meth:`RunStore.clean_temp`. A row is *complete* only when
its series file still has the recorded size and a Parquet footer (:meth:`RunStore.check`;
``verify=True`` also compares the sha256): a damaged or missing file makes the run
incomplete, so a resume redoes it.

SQLite runs in WAL mode with ``synchronous=NORMAL``: a killed process loses nothing that
was committed; a power cut may lose the last commits, never consistency. The series files
are sharded by the first two hex digits of the run id (256 directories, a few hundred
files each at 100,000 runs).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import math
import os
import sqlite3
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.durable import (  # noqa: F401 - atomic_write, sha256_file re-exported
    TMP_MARK,
    atomic_write,
    fsync_dir,
    parquet_footer_ok,
    sha256_file,
)
from orchestrator.summary_table import (  # noqa: F401 - summary_frame re-exported
    LEADING_COLUMNS,
    SUMMARY_COLUMNS,
    arrow_column,
    param_dtypes,
    summary_frame,
)
from swdelay.errors import ConfigurationError

#: Every status a record can carry (``mismatch``: the worker's code or content did not
#: match the run id; nothing was computed).
STATUSES = ("ok", "config_invalid", "fmu_error", "diverged", "timeout", "worker_died",
            "mismatch")

#: Columns of the integer arrays of :meth:`RunStore.summary_columns`, in order.
CODED_COLUMNS = ("controller", "status", "params", "use_dwell_time", "seed", "seed_null",
                 "sample", "sample_null", "stable", "pair")

#: Storage levels: what is kept of each run besides its record.

#: Further columns of records.sqlite (JSON text for params and attrs).
EXTRA_COLUMNS = {"params": "json", "attrs": "json", "scenario": "string",
                 "scenario_sha256": "string", "version": "string", "store": "string",
                 "series_size": "Int64", "series_sha256": "string"}

_SQL_TYPES = {"string": "TEXT", "json": "TEXT", "boolean": "INTEGER", "Int64": "INTEGER",
              "float64": "REAL"}
_ALL = {**LEADING_COLUMNS, **EXTRA_COLUMNS}
DB_NAME = "records.sqlite"
_INSERT = "INSERT OR REPLACE INTO runs ({}) VALUES ({})".format(
    ", ".join(f'"{k}"' for k in _ALL), ", ".join("?" * len(_ALL)))
SUMMARY_CHUNK = 5_000


def _json_text(value) -> str:
    """JSON of a params or attrs dict: sorted keys, non-finite floats as null, NumPy
    scalars as Python numbers."""
    try:                     # plain builtin values (the common case) need no conversion
        return json.dumps(value or {}, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError):
        return json.dumps(_json_value(value or {}), sort_keys=True, allow_nan=False)


def _sql_value(value, kind: str):
    if kind == "json":
        return _json_text(value)
    if value is None or value is pd.NA:
        return None
    if hasattr(value, "item"):
        value = value.item()
    if kind == "boolean":
        return int(bool(value))
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _converter(kind: str) -> Callable:
    """:func:`_sql_value` for one column kind, with a fast path for the common types."""
    generic = lambda v: _sql_value(v, kind)  # noqa: E731
    if kind == "float64":
        return lambda v: v if type(v) is float and v == v else generic(v)
    if kind == "string":
        return lambda v: v if v is None or type(v) is str else generic(v)
    if kind == "Int64":
        return lambda v: v if v is None or type(v) is int else generic(v)
    if kind == "boolean":
        return lambda v: v if v is None else 1 if v is True else 0 if v is False else generic(v)
    if kind == "json":
        return _json_text
    return generic


def _json_value(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if hasattr(value, "item"):
        return _json_value(value.item())
    return value


def _row_dict(names: list[str], row: tuple) -> dict:
    out = {}
    for name, value in zip(names, row):
        kind = _ALL[name]
        if kind == "json":
            value = json.loads(value) if value else {}
        elif kind == "boolean" and value is not None:
            value = bool(value)
        out[name] = value
    return out


#: (column, converter to its SQL value), in column order.
_CONVERTERS = [(name, _converter(kind)) for name, kind in _ALL.items()]


def refuse_old_layout(out_dir) -> None:
    """Refuse, with one line, a batch directory of the first layout (``records/*.json``,
    before ``records.sqlite``): it is neither read nor migrated, and nothing in it changes.

    Raises
    ------
    ConfigurationError
        Naming the directory and what to do.
    """
    root = Path(out_dir)
    if (root / "records").is_dir() and not (root / DB_NAME).is_file():
        raise ConfigurationError(
            f"{str(root)!r} holds a batch in the old layout (records/*.json, written by "
            f"swdelay before {DB_NAME}); this swdelay neither reads nor migrates it: run "
            "the batch again with a new --out (the old directory is left unchanged)")


def check_batch_folder(path: Path) -> None:
    """Raise ConfigurationError if ``path`` exists and is not a directory."""
    if path.exists() and not path.is_dir():
        raise ConfigurationError(f"--out {str(path)!r}: is a file; expected a batch folder")


def damaged_database(db: Path, exc: Exception) -> ConfigurationError:
    """The one-line error of a record database SQLite cannot read (left as it is)."""
    return ConfigurationError(f"{str(db)!r}: not a readable record database ({exc}); it is "
                              "left as it is: move it away, or use a new --out")


class RunStore:
    """Per-run records (SQLite) and time series (sharded Parquet) under one directory.

    Parameters
    ----------
    out_dir : str or pathlib.Path
    create : bool
        Create the directory and the database if missing (default). With False a
        directory without ``records.sqlite`` raises ConfigurationError.
    """

    def __init__(self, out_dir, create: bool = True):
        self.root = Path(out_dir)
        self.runs_dir = self.root / "runs"
        db = self.root / DB_NAME
        check_batch_folder(self.root)
        refuse_old_layout(self.root)
        if not create and not db.is_file():
            raise ConfigurationError(f"{str(out_dir)!r}: not a batch directory (no {DB_NAME})")
        if create:
            self.runs_dir.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(db, timeout=30, isolation_level=None,
                                  check_same_thread=False)
        try:
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            cols = ", ".join(f'"{k}" {_SQL_TYPES[v]}' for k, v in _ALL.items()
                             if k != "run_id")
            self.db.execute(f"CREATE TABLE IF NOT EXISTS runs (run_id TEXT PRIMARY KEY, "
                            f"{cols})")
            self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value)")
            self._add_missing_columns()
            self._fill_engines()
        except sqlite3.DatabaseError as exc:
            self.db.close()
            raise damaged_database(db, exc) from None

    @contextlib.contextmanager
    def _immediate(self):
        """A write transaction taken at once (``BEGIN IMMEDIATE``), rolled back on error."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    def _add_missing_columns(self) -> None:
        """Add the columns a database written before them lacks (``engine``; its values
        are then filled by :meth:`_fill_engines`); ``runs.parquet`` is rebuilt by the next
        :meth:`write_summary`. Nothing else changes."""
        have = {row[1] for row in self.db.execute("PRAGMA table_info(runs)")}
        if all(k in have for k in _ALL):
            return
        with self._immediate():
            have = {row[1] for row in self.db.execute("PRAGMA table_info(runs)")}
            for name in [k for k in _ALL if k not in have]:   # another process may have
                self.db.execute(f"ALTER TABLE runs ADD COLUMN {_q(name)} "   # added it
                                f"{_SQL_TYPES[_ALL[name]]}")
            self.db.execute("DELETE FROM meta WHERE key = 'summary'")

    def _fill_engines(self) -> None:
        """Give rows without an ``engine`` the one they ran on, where it is known.

        Such rows come from code before the column: the rows of a database that gets the
        column now, a run that failed before the loop (no attrs), and rows that older code
        wrote into a migrated directory. Each gets ``attrs.engine``, else the engine of
        ``batch.json`` when every batch described there names the same one; otherwise it
        stays null.
        """
        if self.db.execute("SELECT 1 FROM runs WHERE engine IS NULL LIMIT 1").fetchone() is None:
            return
        try:
            batches = (self.manifest() or {}).get("batches", [])
        except ConfigurationError:          # a damaged batch.json: named where it is read
            batches = []
        engines = {b.get("engine") for b in batches if isinstance(b, dict)}
        only = engines.pop() if len(engines) == 1 else None
        with self._immediate():
            before = self.db.total_changes
            with contextlib.suppress(sqlite3.OperationalError):     # SQLite without JSON
                self.db.execute("UPDATE runs SET engine = json_extract(attrs, '$.engine') "
                                "WHERE engine IS NULL AND json_extract(attrs, '$.engine') "
                                "IS NOT NULL")
            if only in ("python", "compiled"):
                self.db.execute("UPDATE runs SET engine = ? WHERE engine IS NULL", (only,))
            if self.db.total_changes != before:     # runs.parquet is rebuilt with them
                self.db.execute("DELETE FROM meta WHERE key = 'summary'")

    def close(self) -> None:
        """Close the database connection."""
        self.db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def summary_path(self) -> Path:
        """``out_dir/runs.parquet``."""
        return self.root / "runs.parquet"

    @property
    def manifest_path(self) -> Path:
        """``out_dir/batch.json``."""
        return self.root / "batch.json"

    def series_path(self, run_id: str) -> Path:
        """Where the time series of ``run_id`` lives (``runs/<id[:2]>/<id>.parquet``)."""
        return self.runs_dir / run_id[:2] / f"{run_id}.parquet"

    @contextlib.contextmanager
    def lock(self):
        """Hold an exclusive ``flock`` on ``out_dir/.lock`` (released by the kernel on kill).

        Raises
        ------
        ConfigurationError
            If another process is writing this directory.
        """
        fd = os.open(self.root / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EACCES):
                    raise ConfigurationError(
                        f"out_dir {str(self.root)!r} is in use by another batch") from None
                raise
            yield self
        finally:
            os.close(fd)

    def clean_temp(self) -> int:
        """Remove temporary files left by a killed writer; return how many were removed."""
        removed = 0
        dirs = [self.root, self.runs_dir] + [d for d in self.runs_dir.iterdir() if d.is_dir()]
        for d in dirs:
            with os.scandir(d) as entries:
                for entry in entries:
                    if TMP_MARK in entry.name:
                        os.unlink(entry.path)
                        removed += 1
        return removed

    # -- the manifest -------------------------------------------------------------------

    def manifest(self) -> dict | None:
        """The batch description(s) stored in ``batch.json`` (None when absent)."""
        try:
            return json.loads(self.manifest_path.read_text())
        except FileNotFoundError:
            return None
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise ConfigurationError(f"{self.manifest_path}: damaged batch manifest") from None

    def write_manifest(self, manifest: dict) -> None:
        """Write ``batch.json`` atomically."""
        text = json.dumps(manifest, indent=1, sort_keys=True)
        atomic_write(self.manifest_path, lambda p: Path(p).write_text(text))

    # -- writing ------------------------------------------------------------------------

    def commit(self, record: dict, data: bytes | None = None) -> dict:
        """Write the series bytes (if any) then the record's row, each atomically.

        Parameters
        ----------
        record : dict
            Must contain ``run_id`` and a ``status`` from :data:`STATUSES`.
        data : bytes, optional
            The run's Parquet series; its size and sha256 go into the row.

        Returns
        -------
        dict
            The row as stored.
        """
        (values,) = self.commit_many([(record, data)])
        return _row_dict(list(_ALL), values)

    def commit_many(self, items: Iterable[tuple[dict, bytes | None]]) -> list[list]:
        """Commit several runs: every series file first (each atomically), then all rows in
        one SQLite transaction (all or none of them).

        Parameters
        ----------
        items : iterable of (record, data)
            As the arguments of :meth:`commit`.

        Returns
        -------
        list of list
            The SQL values of each row, in column order.

        Raises
        ------
        ConfigurationError
            For a record without a valid status; nothing is then committed.
        """
        items = list(items)
        for record, _ in items:
            if record.get("status") not in STATUSES:
                raise ConfigurationError(f"status: {record.get('status')!r} is not one of "
                                         f"{STATUSES}")
        rows = []
        for record, data in items:
            row = dict(record, series=None, series_size=None, series_sha256=None)
            if data:
                path = self.series_path(record["run_id"])
                path.parent.mkdir(exist_ok=True)
                atomic_write(path, lambda p, data=data: Path(p).write_bytes(data))
                row.update(series=path.relative_to(self.root).as_posix(),
                           series_size=len(data), series_sha256=hashlib.sha256(data).hexdigest())
            rows.append([convert(row.get(k)) for k, convert in _CONVERTERS])
        if rows:
            self.db.execute("BEGIN")
            try:
                self.db.executemany(_INSERT, rows)
            except BaseException:
                self.db.execute("ROLLBACK")
                raise
            self.db.execute("COMMIT")
        return rows

    # -- reading ------------------------------------------------------------------------

    def count(self) -> int:
        """Number of rows (complete or not)."""
        return self.db.execute("SELECT count(*) FROM runs").fetchone()[0]

    def check(self, series: str | None, size: int | None, sha: str | None,
              verify: bool = False) -> str:
        """"" if a row's series file is intact, else why not (see :func:`parquet_footer_ok`)."""
        if not series:
            return ""
        path = self.root / series
        reason = parquet_footer_ok(path, size)
        if not reason and verify and sha256_file(path) != sha:
            reason = "series file sha256 differs from the record"
        return reason

    def completion(self, run_ids: Iterable[str] | None = None, verify: bool = False
                   ) -> tuple[dict[str, str], dict[str, str]]:
        """(status of each complete run, reason of each damaged one), by run id.

        Parameters
        ----------
        run_ids : iterable of str, optional
            Only these (default: every row).
        verify : bool
            Also compare each series file's sha256 with its record.
        """
        done = dict(self.db.execute("SELECT run_id, status FROM runs WHERE series IS NULL"))
        damaged = {}
        for rid, status, series, size, sha in self.db.execute(
                "SELECT run_id, status, series, series_size, series_sha256 FROM runs "
                "WHERE series IS NOT NULL"):
            reason = self.check(series, size, sha, verify)
            if reason:
                damaged[rid] = reason
            else:
                done[rid] = status
        if run_ids is not None:
            wanted = set(run_ids)
            done = {r: s for r, s in done.items() if r in wanted}
            damaged = {r: s for r, s in damaged.items() if r in wanted}
        return done, damaged

    def store_levels(self) -> dict[str, str]:
        """The storage level (``summary``, ``decimated``, ``full``) of each record."""
        return dict(self.db.execute("SELECT run_id, store FROM runs"))

    def damaged(self, verify: bool = False) -> dict[str, str]:
        """Reason by run id for every row whose series file is damaged or missing."""
        out = {}
        for rid, series, size, sha in self.db.execute(
                "SELECT run_id, series, series_size, series_sha256 FROM runs "
                "WHERE series IS NOT NULL"):
            reason = self.check(series, size, sha, verify)
            if reason:
                out[rid] = reason
        return out

    def read_record(self, run_id: str) -> dict | None:
        """The complete record of ``run_id``, or None (no row, or a damaged series file)."""
        names = list(_ALL)
        row = self.db.execute(f"SELECT {', '.join(map(_q, names))} FROM runs WHERE "
                              "run_id = ?", (run_id,)).fetchone()
        if row is None:
            return None
        record = _row_dict(names, row)
        if self.check(record["series"], record["series_size"], record["series_sha256"]):
            return None
        return record

    def records(self, run_ids: Iterable[str] | None = None) -> dict[str, dict]:
        """Complete records by run id (all, or only ``run_ids``); for small batches."""
        names = list(_ALL)
        wanted = None if run_ids is None else set(run_ids)
        out = {}
        for row in self.db.execute(f"SELECT {', '.join(map(_q, names))} FROM runs "
                                   "ORDER BY run_id"):
            record = _row_dict(names, row)
            if wanted is not None and record["run_id"] not in wanted:
                continue
            if not self.check(record["series"], record["series_size"],
                              record["series_sha256"]):
                out[record["run_id"]] = record
        return out

    def summary_columns(self, exclude: Iterable[str] = (), batch: int = SUMMARY_CHUNK
                        ) -> tuple[dict[str, list], Iterator[tuple[np.ndarray, np.ndarray]]]:
        """The columns :mod:`orchestrator.analysis` needs, streamed in run-id order as
        NumPy arrays.

        Parameters
        ----------
        exclude : iterable of str
            Run ids left out (the damaged ones).
        batch : int
            Rows per yielded pair of arrays.

        Returns
        -------
        values : dict
            ``controller``, ``status`` and ``params`` (as dicts): the distinct values that
            the codes below index. A ``params`` dict is a run's overrides plus its
            ``engine`` (:data:`SPEC_COLUMNS`; left out when null), so that the statistics
            keep runs of different engines apart as they keep swept parameters apart.
        batches : iterator of (ints, J)
            ``ints`` has one int64 row per run with the columns :data:`CODED_COLUMNS`: the
            codes of controller, status and params (-1 for null), ``use_dwell_time`` (2
            for null), ``seed`` and ``sample`` (0 for null) with their null flags,
            ``stable`` (1 when true) and ``pair``, a dense code of ``pair_key`` (equal
            keys, equal codes; -1 for null); ``J`` is float64 (NaN for null). SQLite
            computes every code, so no string per run reaches Python. The whole read is
            one snapshot (a read transaction, WAL mode).
        """
        self.db.execute("BEGIN")
        try:
            for ddl in ("DROP TABLE IF EXISTS temp.skip", "DROP TABLE IF EXISTS temp.sets",
                        "CREATE TEMP TABLE skip (run_id TEXT PRIMARY KEY)"):
                self.db.execute(ddl)
            self.db.executemany("INSERT OR IGNORE INTO skip VALUES (?)",
                                ((r,) for r in exclude))
            self.db.execute("CREATE TEMP TABLE sets AS SELECT DISTINCT params, engine FROM "
                            "runs WHERE run_id NOT IN skip")
            self.db.execute("CREATE INDEX temp.sets_params ON sets (params, engine)")
            values = {
                "params": [_with_spec(json.loads(t) if t else {}, engine)
                           for t, engine in self.db.execute(
                               "SELECT params, engine FROM sets ORDER BY rowid")],
                "controller": [c for (c,) in self.db.execute(
                    "SELECT DISTINCT controller FROM runs WHERE controller IS NOT NULL AND "
                    "run_id NOT IN skip")],
                "status": list(STATUSES)}

            def case(column):
                whens = " ".join(f"WHEN ? THEN {i}" for i in range(len(values[column])))
                return f"CASE {column} {whens} ELSE -1 END" if whens else "-1"

            cur = self.db.execute(
                f"SELECT {case('controller')}, {case('status')}, sets.rowid - 1, "
                "ifnull(use_dwell_time, 2), ifnull(seed, 0), seed IS NULL, "
                "ifnull(sample, 0), sample IS NULL, stable IS 1, "
                "CASE WHEN pair_key IS NULL THEN -1 "
                "ELSE dense_rank() OVER (ORDER BY pair_key) END, J "
                "FROM runs JOIN sets ON runs.params IS sets.params "
                "AND runs.engine IS sets.engine "
                "WHERE run_id NOT IN skip ORDER BY run_id",
                values["controller"] + values["status"])
        except BaseException:
            self.db.execute("ROLLBACK")
            raise

        def batches():
            try:
                while rows := cur.fetchmany(batch):
                    yield (np.array([r[:-1] for r in rows], dtype=np.int64),
                           np.array([r[-1] for r in rows], dtype=float))
            finally:
                cur.close()
                self.db.execute("COMMIT")

        return values, batches()

    def _last_change(self) -> int:
        """Largest rowid: grows with every commit (INSERT OR REPLACE gives a new rowid)."""
        return self.db.execute("SELECT coalesce(max(rowid), 0) FROM runs").fetchone()[0]

    def write_summary(self, if_stale: bool = False) -> int:
        """Rebuild ``runs.parquet`` atomically from the rows, streaming; return the row count.

        Its columns: :data:`SUMMARY_COLUMNS`, :data:`SPEC_COLUMNS` (``engine``), then one
        per swept parameter. Two passes over the database: one for the parameter columns
        and their types, one that writes row groups of :data:`SUMMARY_CHUNK` rows straight
        into Arrow arrays; memory stays bounded by one chunk whatever the batch size. With
        ``if_stale`` the file is kept when no run was committed since it was written.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        last = self._last_change()
        if if_stale and self.summary_path.is_file():
            row = self.db.execute("SELECT value FROM meta WHERE key = 'summary'").fetchone()
            if row is not None and row[0] == last:
                return self.count()
        dtypes = {k: v for k, v in param_dtypes(
            json.loads(text) if text else {} for (text,) in
            self.db.execute("SELECT DISTINCT params FROM runs")).items()
            if k not in LEADING_COLUMNS}
        keys = list(dtypes)
        schema = pa.Schema.from_pandas(summary_frame([], dtypes), preserve_index=False)
        names = list(LEADING_COLUMNS)
        total = [0]

        def write(path):
            with pq.ParquetWriter(path, schema) as writer:
                cur = self.db.execute(f"SELECT {', '.join(map(_q, names))}, params FROM runs "
                                      "ORDER BY run_id")
                while rows := cur.fetchmany(SUMMARY_CHUNK):
                    columns = list(zip(*rows))
                    params = [json.loads(t) if t else {} for t in columns[-1]]
                    arrays = [arrow_column(col, LEADING_COLUMNS[n]) for n, col in
                              zip(names, columns)]
                    arrays += [arrow_column([p.get(k) for p in params], dtypes[k]) for k in keys]
                    writer.write_table(pa.Table.from_arrays(arrays, schema=schema))
                    total[0] += len(rows)

        atomic_write(self.summary_path, write)
        self.db.execute("INSERT OR REPLACE INTO meta VALUES ('summary', ?)", (last,))
        return total[0]

    def read_summary_schema(self) -> list[str]:
        """Column names of ``runs.parquet``."""
        import pyarrow.parquet as pq

        return list(pq.read_schema(self.summary_path).names)

    def read_summary(self, columns: list[str] | None = None,
                     exclude: Iterable[str] = ()) -> pd.DataFrame:
        """``runs.parquet`` as a DataFrame, via pyarrow.dataset.

        Parameters
        ----------
        columns : list of str, optional
            Only these columns (``run_id`` is read for the filter only, unless listed).
        exclude : iterable of str
            Run ids whose rows are left out.
        """
        import pyarrow.compute as pc
        import pyarrow.dataset as ds

        exclude = list(exclude)
        dataset = ds.dataset(self.summary_path, format="parquet")
        where = ~pc.field("run_id").isin(exclude) if exclude else None
        return dataset.to_table(columns=columns, filter=where).to_pandas()


def _with_spec(params: dict, engine: str | None) -> dict:
    """A run's params plus its engine (see :meth:`RunStore.summary_columns`)."""
    return params if engine is None else {**params, "engine": engine}


def _q(name: str) -> str:
    return f'"{name}"'
