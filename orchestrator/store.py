"""The durable, resumable result store of a batch directory.

Layout of ``out_dir``::

    out_dir/
      .lock                    flock held by the one driver writing the directory
      records/<run_id>.json    one small record per finished run: the completion mark
      runs/<run_id>.parquet    the run's time series (SimulationResult.to_parquet layout)
      runs.parquet             summary table, rebuilt from records/ (never appended to)

Every file is written atomically: a temporary ``<name>.tmp-<uuid>`` in the same
directory, flushed and fsync'ed, then ``os.replace``'d into place and the directory
fsync'ed. The time series is committed before the record, so a record always points at a
complete file; a run killed at any point leaves either nothing or a stray temporary file,
which :meth:`RunStore.clean_temp` removes. Resume is a set difference: the run_ids of the
batch minus those with a record (checklist E3, E5, E6 of docs/batch.md).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import math
import os
import uuid
from collections.abc import Callable, Iterable
from pathlib import Path

import pandas as pd

from swdelay.errors import ConfigurationError

#: Every status a record can carry.
STATUSES = ("ok", "config_invalid", "fmu_error", "diverged", "timeout", "worker_died")

#: Columns of ``runs.parquet`` in this order (swept parameters follow, sorted by key).
SUMMARY_COLUMNS = {
    "run_id": "string", "controller": "string", "use_dwell_time": "boolean",
    "seed": "Int64", "sample": "Int64", "status": "string", "J": "float64",
    "final_state_norm": "float64", "max_state_norm": "float64",
    "initial_state_norm": "float64", "decay_ratio": "float64", "stable": "boolean",
    "wall_s": "float64", "error": "string",
    "attempts": "Int64", "pair_key": "string", "fmu_sha256": "string",
    "host": "string", "pid": "Int64", "finished": "string",
}

_TMP_MARK = ".tmp-"


def fsync_dir(path: Path) -> None:
    """fsync a directory so a rename inside it survives a power cut."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Path], object]) -> Path:
    """Write ``path`` atomically: ``write(tmp)``, fsync, ``os.replace``, fsync the directory.

    Parameters
    ----------
    path : pathlib.Path
        Final name.
    write : callable
        ``write(tmp_path)`` creates the file at the temporary path (same directory).

    Returns
    -------
    pathlib.Path
        ``path``. On any error the temporary file is removed and the error re-raised; the
        final name is then either absent or still holds its previous complete content.
    """
    path = Path(path)
    tmp = path.with_name(f"{path.name}{_TMP_MARK}{uuid.uuid4().hex}")
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return path


def _json_value(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item"):
        return _json_value(value.item())
    return value


class RunStore:
    """Per-run records and time series under one batch directory.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Created if missing.
    """

    def __init__(self, out_dir):
        self.root = Path(out_dir)
        self.records_dir = self.root / "records"
        self.runs_dir = self.root / "runs"
        for d in (self.root, self.records_dir, self.runs_dir):
            d.mkdir(parents=True, exist_ok=True)

    @property
    def summary_path(self) -> Path:
        """``out_dir/runs.parquet``."""
        return self.root / "runs.parquet"

    def record_path(self, run_id: str) -> Path:
        """Where the record of ``run_id`` lives."""
        return self.records_dir / f"{run_id}.json"

    def timeseries_path(self, run_id: str) -> Path:
        """Where the time series of ``run_id`` lives."""
        return self.runs_dir / f"{run_id}.parquet"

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
        for d in (self.root, self.records_dir, self.runs_dir):
            for p in d.iterdir():
                if _TMP_MARK in p.name:
                    p.unlink(missing_ok=True)
                    removed += 1
        return removed

    # -- writing ----------------------------------------------------------------------

    def commit(self, record: dict, result=None) -> dict:
        """Write the time series (if any) then the record, each atomically.

        Parameters
        ----------
        record : dict
            Must contain ``run_id`` and a ``status`` from :data:`STATUSES`.
        result : SimulationResult, optional
            Written to ``runs/<run_id>.parquet`` first (also for failed runs: the rows
            recorded before the failure).

        Returns
        -------
        dict
            The record as stored (``timeseries`` set to the file name or None).
        """
        if record.get("status") not in STATUSES:
            raise ConfigurationError(f"status: {record.get('status')!r} is not one of "
                                     f"{STATUSES}")
        run_id = record["run_id"]
        stored = {k: _json_value(v) for k, v in record.items()}
        stored["timeseries"] = None
        if result is not None and len(result.df):
            path = self.timeseries_path(run_id)
            atomic_write(path, result.to_parquet)
            stored["timeseries"] = f"runs/{path.name}"
        text = json.dumps(stored, sort_keys=True, allow_nan=False)
        atomic_write(self.record_path(run_id), lambda p: Path(p).write_text(text))
        return stored

    # -- reading ----------------------------------------------------------------------

    def read_record(self, run_id: str) -> dict | None:
        """The complete record of ``run_id``, or None if it has none (or an unusable one)."""
        path = self.record_path(run_id)
        try:
            record = json.loads(path.read_text())
        except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
            return None
        if record.get("run_id") != run_id or record.get("status") not in STATUSES:
            return None
        ts = record.get("timeseries")
        if ts and not (self.root / ts).is_file():
            return None
        return record

    def records(self, run_ids: Iterable[str] | None = None) -> dict[str, dict]:
        """Complete records by run_id (all in the directory, or only ``run_ids``)."""
        if run_ids is None:
            run_ids = sorted(p.stem for p in self.records_dir.glob("*.json"))
        out = {}
        for rid in run_ids:
            record = self.read_record(rid)
            if record is not None:
                out[rid] = record
        return out

    def write_summary(self, records: Iterable[dict] | None = None) -> pd.DataFrame:
        """Rebuild ``runs.parquet`` atomically from the records; return the table."""
        rows = list(self.records().values() if records is None else records)
        table = summary_frame(rows)
        atomic_write(self.summary_path,
                     lambda p: table.to_parquet(p, index=False, engine="pyarrow"))
        return table


def summary_frame(rows: list[dict]) -> pd.DataFrame:
    """The summary table of records: :data:`SUMMARY_COLUMNS`, then ``param.*`` keys.

    Swept parameters are stored in each record under ``params`` (override key -> value)
    and appear as one column per key, e.g. ``plant.D``; a key absent from a record is null.
    """
    base = {col: [r.get(col) for r in rows] for col in SUMMARY_COLUMNS}
    frame = pd.DataFrame(base).astype(SUMMARY_COLUMNS)
    keys = sorted({k for r in rows for k in (r.get("params") or {})} - set(SUMMARY_COLUMNS))
    for key in keys:
        values = [(r.get("params") or {}).get(key) for r in rows]
        dtype = _param_dtype(values)
        if dtype == "string":
            values = [v if v is None or isinstance(v, str) else json.dumps(v) for v in values]
        frame[key] = pd.Series(values, dtype=dtype)
    return frame.sort_values("run_id", kind="stable").reset_index(drop=True)


def _param_dtype(values: list) -> str:
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return "boolean"
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return "Int64"
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       for v in present):
        return "float64"
    return "string"
