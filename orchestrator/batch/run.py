"""run_batch: validate every spec, check the directory's batch, run what is missing.

Order of work, so that bad input costs nothing and leaves nothing behind:

1. every spec is prepared (scenario read and validated once per distinct overrides); any
   invalid spec stops the batch with one error listing them, before anything runs;
2. an existing directory is checked: its manifest (``batch.json``) must describe the same
   batch (or ``append=True``), and its complete records are found (size and Parquet footer
   of each series file; with ``verify`` also its sha256);
3. the executor is started (a Dask scheduler that is unreachable or has no workers fails
   here, within ``connect_timeout``);
4. only then is the directory created, locked and the manifest written; the missing runs
   are executed and the outcomes committed as they arrive (those that arrive together,
   one Dask chunk or one round of the process pool, in one SQLite transaction).
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from orchestrator.batch.executors import CONNECT_TIMEOUT, EXECUTORS, open_executor
from orchestrator.batch.identity import code_identity
from orchestrator.batch.spec import RunSpec
from orchestrator.batch.tasks import Task
from orchestrator.store import (
    DB_NAME,
    STATUSES,
    RunStore,
    check_batch_folder,
    refuse_old_layout,
)
from swdelay.constants import STORE_LEVELS
from swdelay.errors import ConfigurationError

MANIFEST_FORMAT = 1

#: Invalid specs named in the error before "... and N more".
SHOWN_INVALID = 8


@dataclass
class BatchReport:
    """What :func:`run_batch` did.

    Attributes
    ----------
    out_dir : pathlib.Path
    total : int
        Distinct run ids in the batch.
    skipped : int
        Already complete in ``out_dir`` (resume).
    executed : int
        Runs recorded by this call.
    statuses : collections.Counter
        Status counts over the whole batch (skipped runs included).
    wall_s : float
        Wall time of the execution phase.
    run_ids : list of str
        The batch's run ids, in spec order.
    damaged : dict
        Run id -> reason, for the records whose series file was damaged (redone).
    kept_below : int
        Runs already complete that were stored at a lower level than this call's
        ``store`` (kept as they are: a resume recomputes nothing that is complete).
    store : str
        The storage level this call asked for (``run_batch(..., store=...)``): the level
        of every run it recorded.
    """

    out_dir: Path
    total: int
    skipped: int
    executed: int
    statuses: Counter
    wall_s: float
    run_ids: list
    damaged: dict
    kept_below: int = 0
    store: str = "summary"

    @property
    def throughput(self) -> float:
        """Runs recorded per second of wall time (0 when nothing ran)."""
        return self.executed / self.wall_s if self.executed and self.wall_s > 0 else 0.0

    def line(self) -> str:
        """The closing line of the CLI: counts, statuses and throughput."""
        counts = ", ".join(f"{k} {v}" for k, v in sorted(self.statuses.items()))
        redone = f"; {len(self.damaged)} damaged redone" if self.damaged else ""
        if self.kept_below:
            redone += (f"; {self.kept_below} of them stored below --store {self.store}, kept "
                       "as they are (a new --out stores them at this level)")
        return (f"{self.executed} runs in {self.wall_s:.1f} s = {self.throughput:.2f} runs/s "
                f"({self.skipped} already complete{redone}; {self.total} in batch: {counts}) "
                f"-> {self.out_dir}")


def prepare_tasks(specs: Iterable[RunSpec], runner) -> list[Task]:
    """Prepare each spec with ``runner.prepare``, dropping duplicate run ids.

    Raises
    ------
    ConfigurationError
        One line per distinct problem (the first :data:`SHOWN_INVALID`), each with the
        number of runs it affects and one of them; no task runs.
    """
    seen, tasks, count = set(), [], 0
    bad: dict[str, list[RunSpec]] = {}
    for spec in specs:
        count += 1
        try:
            task = runner.prepare(spec)
        except ConfigurationError as exc:
            bad.setdefault("; ".join(exc.problems), []).append(spec)
            continue
        if task.run_id not in seen:
            seen.add(task.run_id)
            tasks.append(task)
    if bad:
        total = sum(len(v) for v in bad.values())
        lines = [f"{why} ({len(group)} run{'s' if len(group) > 1 else ''}, e.g. "
                 f"{group[0].describe()})" for why, group in list(bad.items())[:SHOWN_INVALID]]
        if len(bad) > SHOWN_INVALID:
            lines.append(f"... and {len(bad) - SHOWN_INVALID} more problems")
        lines[0] = f"{total} of {count} runs are invalid, nothing was run: {lines[0]}"
        raise ConfigurationError(lines)
    return tasks


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit="run", disable=not enabled or total == 0,
                file=sys.stderr, dynamic_ncols=True, smoothing=0.1)


def describe_batch(batch: dict) -> str:
    """One line naming a batch description (for the mixing error).

    Every key that tells two batches apart is named: command, scenario, engine, seed,
    grid, overrides and the code identity.
    """
    parts = [str(batch.get("command", "?"))]
    for key in ("scenario", "engine", "seed", "grid", "overrides"):
        if batch.get(key) not in (None, {}, []):
            parts.append(f"{key} {batch[key]}")
    code = batch.get("code") or {}
    parts.append(f"swdelay {code.get('version')} code {str(code.get('sha256'))[:12]}")
    return ", ".join(parts)


def _check_manifest(manifest: dict | None, batch: dict, out_dir, append: bool) -> dict:
    """The manifest to write; refuses a directory made by different work."""
    batches = list((manifest or {}).get("batches", []))
    if batch in batches:
        return {"format": MANIFEST_FORMAT, "batches": batches}
    if batches and not append:
        raise ConfigurationError(
            f"--out {str(out_dir)!r} holds a different batch ({describe_batch(batches[0])}); "
            f"this one is {describe_batch(batch)}. Use another --out, or --append to add "
            "this work to it (summaries then pool both, keeping runs of different engines "
            "apart)")
    return {"format": MANIFEST_FORMAT, "batches": batches + [batch]}


def _check_arguments(executor, scheduler, workers, retries, timeout, store, rerun,
                     connect_timeout) -> None:
    if executor not in EXECUTORS:
        raise ConfigurationError(f"executor: {executor!r} is not one of {EXECUTORS}")
    if scheduler and executor != "dask":
        raise ConfigurationError("scheduler: only valid with executor='dask'")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ConfigurationError(f"--workers: {workers!r} is not an integer >= 1")
    if not isinstance(retries, int) or retries < 0:
        raise ConfigurationError(f"retries: {retries!r} is not >= 0")
    if timeout is not None and not (isinstance(timeout, (int, float)) and 0 < timeout < math.inf):
        raise ConfigurationError(f"--timeout: {timeout!r} is not a finite number of seconds > 0")
    if not (isinstance(connect_timeout, (int, float)) and 0 < connect_timeout < math.inf):
        raise ConfigurationError(f"--connect-timeout: {connect_timeout!r} is not a finite "
                                 "number > 0")
    if store not in STORE_LEVELS:
        raise ConfigurationError(f"--store: {store!r} is not one of {', '.join(STORE_LEVELS)}")
    unknown = sorted(set(rerun) - set(STATUSES))
    if unknown:
        raise ConfigurationError(f"--rerun-failed: unknown status(es) {', '.join(unknown)}; "
                                 f"known: {', '.join(STATUSES)}")


def run_batch(specs: Iterable[RunSpec], executor: str = "serial", workers: int | None = None,
              scheduler: str | None = None, out_dir=".", retries: int = 2,
              timeout: float | None = None, progress: bool = False, runner=None,
              rerun: Sequence[str] = (), store: str = "summary", verify: bool = False,
              batch: dict | None = None, append: bool = False,
              connect_timeout: float = CONNECT_TIMEOUT) -> BatchReport:
    """Run every spec without a complete record in ``out_dir`` and record the results.

    Parameters
    ----------
    specs : iterable of RunSpec
    executor : {"serial", "processes", "dask"}
    workers : int, optional
        Worker processes (default: CPU count); ignored by ``"serial"`` and with
        ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``executor="dask"`` only).
    out_dir : path
        Batch directory (see :mod:`orchestrator.store` for the layout).
    retries : int
        Extra attempts for a run whose worker died; model errors are never retried.
    timeout : float, optional
        Wall-clock budget per run in seconds (``timeout`` status when exceeded).
    progress : bool
        Show a tqdm progress bar on stderr.
    runner : object, optional
        ``prepare(spec) -> Task`` on the driver and ``runner(task) -> SimulationResult``
        on the workers; default :class:`~orchestrator.batch.runner.ScenarioRunner`.
    rerun : sequence of str
        Statuses whose existing records are run again (``--rerun-failed``).
    store : {"summary", "decimated", "full"}
        What is kept of each run besides its record (not part of the run id).
    verify : bool
        Check the sha256 of every existing series file, not only its size and footer.
    batch : dict, optional
        Description of the batch (command, scenario, seed or grid) kept in ``batch.json``;
        a directory holding a different description is refused unless ``append``.
    append : bool
        Allow adding this batch to a directory made by another.
    connect_timeout : float
        Seconds to reach a Dask scheduler and to wait for its first worker.

    Returns
    -------
    BatchReport

    Raises
    ------
    ConfigurationError
        For invalid arguments or specs, a directory holding another batch, or a Dask
        scheduler that cannot be used; nothing has then been run or written.
    """
    _check_arguments(executor, scheduler, workers, retries, timeout, store, rerun,
                     connect_timeout)
    if runner is None:
        from orchestrator.batch.runner import ScenarioRunner

        runner = ScenarioRunner()
    out_dir = Path(out_dir)
    check_batch_folder(out_dir)
    tasks = prepare_tasks(specs, runner)
    ids = [t.run_id for t in tasks]
    described = dict(batch or {"command": "run_batch", "scenario": sorted(
        {t.scenario_sha256[:16] for t in tasks}), "engine": ",".join(sorted(
            {t.spec.engine for t in tasks})) or None}, code=code_identity())
    options = dict(workers=workers, scheduler=scheduler, timeout=timeout, retries=retries,
                   connect_timeout=connect_timeout)
    refuse_old_layout(out_dir)
    if not (out_dir / DB_NAME).is_file():
        manifest = _check_manifest(None, described, out_dir, append)
        if not tasks:
            return BatchReport(out_dir, 0, 0, 0, Counter(), 0.0, ids, {}, store=store)
        with open_executor(executor, runner, **options) as run:   # may fail: nothing made
            with RunStore(out_dir) as db, db.lock():
                db.write_manifest(manifest)
                return _run(db, tasks, ids, run, _split(tasks, {}, rerun, store), progress,
                            {}, store)
    with RunStore(out_dir, create=False) as db, db.lock():
        manifest = _check_manifest(db.manifest(), described, out_dir, append)
        db.clean_temp()
        done, damaged = db.completion(verify=verify)     # every row: one pass below
        todo, statuses = _split(tasks, done, rerun, store)
        if damaged:
            wanted = set(ids)
            damaged = {r: why for r, why in damaged.items() if r in wanted}
        if not todo:
            executor = "serial"        # nothing to run: start no pool, no cluster
        kept_below = 0
        if store != STORE_LEVELS[0]:          # nothing is stored below the lowest level
            rank = {level: i for i, level in enumerate(STORE_LEVELS)}
            levels, running = db.store_levels(), {t.run_id for t in todo}
            kept_below = sum(1 for r in ids if r in done and r not in running
                             and rank.get(levels.get(r), 0) < rank[store])
        with open_executor(executor, runner, **options) as run:
            db.write_manifest(manifest)
            report = _run(db, tasks, ids, run, (todo, statuses), progress, damaged, store)
            return replace(report, kept_below=kept_below)


def _split(tasks: list[Task], done: dict[str, str], rerun, store: str
           ) -> tuple[list[Task], Counter]:
    """(the tasks to run, at storage level ``store``; status counts of the others)."""
    todo, statuses = [], Counter()
    for task in tasks:
        status = done.get(task.run_id)
        if status is None or status in rerun:
            todo.append(task.with_store(store))
        else:
            statuses[status] += 1
    return todo, statuses


def _run(db: RunStore, tasks: list[Task], ids: list[str], run, split: tuple,
         progress: bool, damaged: dict, store: str) -> BatchReport:
    todo, statuses = split
    skipped = sum(statuses.values())
    wall = _execute(db, todo, run, statuses, progress)
    db.write_summary(if_stale=True)
    return BatchReport(db.root, len(tasks), skipped, len(todo), statuses, wall, ids, damaged,
                       store=store)


def _execute(db: RunStore, todo: list[Task], run, statuses: Counter, progress: bool) -> float:
    start = time.perf_counter()
    with _progress(len(todo), progress) as bar:
        for outs in (run(todo) if todo else ()):
            db.commit_many((out.record, out.data) for out in outs)
            statuses.update(out.record["status"] for out in outs)
            bar.update(len(outs))
            bad = {k: v for k, v in statuses.items() if k != "ok"}
            if bad:
                bar.set_postfix(bad, refresh=False)
    return time.perf_counter() - start
