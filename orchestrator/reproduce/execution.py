"""Execution of the reproduction's runs on :mod:`orchestrator.batch`'s executors.

This is the only module of :mod:`orchestrator.reproduce` that starts simulations:

- :class:`Runner` turns :class:`~orchestrator.reproduce.plan.PaperRun` cases into batch
  tasks (:class:`~orchestrator.reproduce.runner.PaperRunner`), runs each configuration
  once on an executor of :func:`orchestrator.batch.executors.open_executor` (``processes``:
  spawned workers with one BLAS thread, SIGINT left to the driver; ``serial``: in this
  process) with a progress bar of fixed length per batch, and reduces each batch record
  to a :class:`RunOutcome`;
- :class:`RunCache` keeps the finished outcomes in the output folder, keyed by the batch
  run id, so a rerun reuses exactly the runs it describes.

The runs of the published algorithm (the oracle of the compat pipeline) are batch tasks
like the others (``PaperRun(published=True)``).

Nothing is written to a batch store: the reproduction keeps a series only for the runs its
figures show, and its own output folder (:mod:`orchestrator.outputs`) is the result.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from orchestrator.durable import sha256_file
from orchestrator.reproduce.plan import PaperRun
from orchestrator.reproduce.runner import J_KEY, J_OTHER_KEY, PaperRunner, run_spec
from swdelay.errors import FMUError

log = logging.getLogger(__name__)

#: Rows of the series kept for the figures (every k-th row and the last).
KEPT_ROWS = 2500


@dataclass
class RunOutcome:
    """What a worker returns for a :class:`PaperRun`.

    Attributes
    ----------
    spec : PaperRun
    status : str
        The :class:`~orchestrator.results.SimulationResult` status.
    J : float
        J over [0, 10] by the run's own rule (trapezoid for compat, exact otherwise);
        ``inf`` when the run did not reach t = 10.
    J_other : float
        J by the other rule (for the report).
    decay : float
        :func:`~orchestrator.results.decay_ratio` (``inf`` for a run that diverged).
    stable : bool
        :func:`~orchestrator.results.is_stable` (the run finished and
        ``decay < STABLE_DECAY_RATIO``).
    wall : float
        Wall-clock seconds of the run on its worker.
    df : DataFrame or None
        The (downsampled) recorded run when ``spec.keep``.
    message : str
    """

    spec: PaperRun
    status: str
    J: float
    J_other: float
    decay: float
    stable: bool
    wall: float
    df: pd.DataFrame | None = None
    message: str = ""


def outcome_of(spec: PaperRun, record: dict, data: bytes | None) -> RunOutcome:
    """The :class:`RunOutcome` of a batch record (and the series bytes of a kept run).

    The verdict and decay ratio are the record's (:func:`orchestrator.results.is_stable`
    over the run's horizon; ``inf`` for a run that did not finish), J over [0, PAPER_T] the
    :class:`~orchestrator.reproduce.runner.PaperRunner`'s.

    Raises
    ------
    FMUError
        When the worker produced no result (an exception, a worker that died, a task that
        is not what its run id says): the error of the record, on one line.
    """
    attrs = record.get("attrs") or {}
    if J_KEY not in attrs:
        why = str(record.get("error") or record["status"]).strip().splitlines()[0]
        raise FMUError(f"reproduce run {spec.label} ({spec.discretization}, h = {spec.h:g}, "
                       f"T = {spec.T:g}, delay steps {spec.delay_steps}): "
                       f"{record['status']}: {why}")
    df = None
    if spec.keep and data is not None:
        import pyarrow.parquet as pq

        from orchestrator.figures import downsample

        df = pq.read_table(io.BytesIO(data)).to_pandas()
        df.attrs = {}
        df = df if spec.published else downsample(df, KEPT_ROWS)
    decay = record.get("decay_ratio")
    return RunOutcome(spec, record["status"], float(attrs[J_KEY]), float(attrs[J_OTHER_KEY]),
                      math.inf if decay is None else float(decay), bool(record["stable"]),
                      float(record["wall_s"]), df, record.get("error") or "")


# ----------------------------------------------------------------------------- resume cache

_SCALARS = ("status", "J", "J_other", "decay", "stable", "wall", "message")


class RunCache:
    """Finished outcomes in ``folder``, keyed by the batch run id of what was run.

    The run id (:meth:`orchestrator.batch.RunSpec.run_id`) is the digest of the scenario's
    content (with the extended signal inlined for the mismatch runs), the overrides of the
    :class:`PaperRun` (``keep`` aside), the plant FMU's identity and the code's identity,
    so an entry is reused only for exactly the run it describes. Each entry is
    ``<id>.json`` (the scalars) plus ``<id>.parquet`` (the downsampled run, for runs kept
    for the figures), written to a temporary name and renamed, so an interrupted write
    leaves no entry. The JSON carries the sha256 of the frame and a digest of its own
    scalars: an entry that cannot be read or does not match them (a truncated file, a
    changed byte) is ignored with a warning naming it, and the run is simulated again.
    """

    def __init__(self, folder):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    def get(self, run_id: str, spec: PaperRun) -> RunOutcome | None:
        """The stored outcome of ``spec`` (with its df when ``spec.keep``), or None."""
        meta, frame = self.folder / f"{run_id}.json", self.folder / f"{run_id}.parquet"
        if not meta.is_file() or (spec.keep and not frame.is_file()):
            return None
        try:
            raw = json.loads(meta.read_text())
            scalars = {k: raw[k] for k in _SCALARS}
            if raw.get("digest") != _digest(scalars, raw.get("frame_sha256")):
                raise ValueError("its content does not match the digest it was stored with")
            if frame.is_file() and sha256_file(frame) != raw["frame_sha256"]:
                raise ValueError(f"{frame.name} does not match the sha256 it was stored with")
            df = pd.read_parquet(frame) if frame.is_file() else None
            outcome = RunOutcome(spec=replace(spec, keep=df is not None), df=df, **scalars)
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            log.warning("ignoring unreadable cached run %s (%s); running it again", meta, exc)
            return None
        return outcome

    def put(self, run_id: str, outcome: RunOutcome) -> None:
        """Store an outcome atomically."""
        frame_sha = None
        if outcome.df is not None:
            tmp = self.folder / f".{run_id}.parquet.tmp"
            outcome.df.to_parquet(tmp, index=False)
            frame_sha = sha256_file(tmp)
            os.replace(tmp, self.folder / f"{run_id}.parquet")
        scalars = {k: getattr(outcome, k) for k in _SCALARS}
        tmp = self.folder / f".{run_id}.json.tmp"
        tmp.write_text(json.dumps(scalars | {"frame_sha256": frame_sha,
                                             "digest": _digest(scalars, frame_sha)}))
        os.replace(tmp, self.folder / f"{run_id}.json")


def _digest(scalars: dict, frame_sha: str | None) -> str:
    """sha256 of an entry's scalars and its frame's sha256, as stored in its JSON."""
    text = json.dumps([scalars, frame_sha], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


# ----------------------------------------------------------------------------- running


class Runner:
    """Run :class:`PaperRun` cases on a batch executor, each configuration once.

    Use it as a context manager: the executor is opened once (``processes``: the workers
    start once and serve every :meth:`run` of the reproduction, the bisection rounds
    included) and stopped on exit, at once on Ctrl-C. Outside a ``with`` block each
    :meth:`run` opens and stops its own executor.

    Parameters
    ----------
    runner : PaperRunner
        Prepares the batch tasks (and simulates them on the workers).
    D_c : float
        The controller's delay (see :func:`~orchestrator.reproduce.runner.run_spec`).
    executor : {"processes", "serial"}
        :func:`orchestrator.batch.executors.open_executor`'s ``processes`` (``workers``
        spawned processes, one BLAS thread each) or ``serial`` (this process).
    workers : int
    progress : bool
        Show a tqdm bar on stderr for each batch; its total is the number of runs the
        batch simulates, fixed when the batch starts.
    cache : RunCache, optional
        Finished runs to reuse, and where new ones are stored.
    """

    def __init__(self, runner: PaperRunner, D_c: float, executor: str = "processes",
                 workers: int = 2, progress: bool = False, cache: RunCache | None = None):
        self.runner, self.D_c = runner, D_c
        self.executor, self.workers = executor, workers
        self.progress, self.cache = progress, cache
        self.outcomes: dict[PaperRun, RunOutcome] = {}
        self.simulated: list[PaperRun] = []
        self.reused: list[PaperRun] = []
        self._stack: contextlib.ExitStack | None = None
        self._run = None

    def __enter__(self) -> Runner:
        from orchestrator.batch.executors import open_executor

        self._stack = contextlib.ExitStack()
        self._run = self._stack.enter_context(
            open_executor(self.executor, self.runner, workers=self.workers))
        return self

    def __exit__(self, *exc) -> None:
        stack, self._stack, self._run = self._stack, None, None
        stack.close()

    def _known(self, spec: PaperRun) -> RunOutcome | None:
        hit = self.outcomes.get(replace(spec, keep=False))
        if hit is not None and (not spec.keep or hit.df is not None):
            return hit
        return None

    def _cached(self, spec: PaperRun, run_id: str) -> RunOutcome | None:
        hit = self.cache.get(run_id, spec) if self.cache is not None else None
        if hit is not None:
            self.outcomes[replace(spec, keep=False)] = hit
            self.reused.append(spec)
        return hit

    def run(self, specs: Sequence[PaperRun], desc: str = "runs") -> list[RunOutcome]:
        """Return the outcome of every spec, simulating the ones not known yet."""
        todo: dict[PaperRun, PaperRun] = {}
        for spec in specs:
            if self._known(spec) is None:
                key = replace(spec, keep=False)
                todo[key] = spec if spec.keep else todo.get(key, spec)
        tasks, by_id = [], {}
        for spec in sorted(todo.values(), key=lambda s: -s.T / s.h):   # longest first
            task = self.runner.prepare(run_spec(spec, self.D_c))
            if self._cached(spec, task.run_id) is None:
                tasks.append(task.with_store("full") if spec.keep else task)
                by_id[task.run_id] = spec
        self._execute(tasks, by_id, desc)
        return [self._known(s) for s in specs]

    def _execute(self, tasks: list, by_id: dict, desc: str) -> None:
        if not tasks:
            return
        if self._run is None:
            with self:
                return self._execute(tasks, by_id, desc)
        from tqdm import tqdm

        with tqdm(total=len(tasks), desc=desc, unit="run", disable=not self.progress,
                  dynamic_ncols=True, leave=False) as bar:
            for arrived in self._run(tasks):    # the outcomes that arrived together
                for out in arrived:
                    run_id = out.record["run_id"]
                    outcome = outcome_of(by_id[run_id], out.record, out.data)
                    self.outcomes[replace(outcome.spec, keep=False)] = outcome
                    self.simulated.append(outcome.spec)
                    if self.cache is not None:
                        self.cache.put(run_id, outcome)
                    bar.update(1)
