"""Execution of the reproduction's runs: worker processes, reduction to outcomes, resume cache.

This is the only module of :mod:`orchestrator.reproduce` that runs simulations. Its
interface is narrow on purpose, so that it can be switched to :mod:`orchestrator.batch`
later without touching the plan, the margins, the figures or the report:

- :func:`run_case` turns one :class:`~orchestrator.reproduce.plan.PaperRun` into a
  :class:`RunOutcome` (in whatever process it runs);
- :class:`Runner` runs a list of them (each configuration once, reusing finished runs
  from a :class:`RunCache`) and arbitrary jobs (:meth:`Runner.map`), each batch with its
  own progress bar of fixed length.

BLAS threads: the workers are forked after NumPy has loaded OpenBLAS, so setting
``OPENBLAS_NUM_THREADS`` in the initializer has no effect. The initializer therefore
limits the already-loaded BLAS pools with ``threadpoolctl.threadpool_limits(1)``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.reproduce.plan import PAPER_T, PaperRun, load_paper, scenario_overrides
from orchestrator.results import decay_ratio, is_stable

log = logging.getLogger(__name__)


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
        Wall-clock seconds of the run.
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


# ----------------------------------------------------------------------------- workers

_WORKER: dict = {}


def worker_init(signal_csv: str | None) -> None:
    """Process initialiser: one BLAS thread, SIGINT left to the parent, the signal loaded once.

    ``threadpool_limits(1)`` acts on the BLAS libraries already loaded (the parent imported
    NumPy before the fork, so environment variables set here would be ignored). SIGINT is
    ignored in the workers: on Ctrl-C the parent terminates them and reports one line. The
    FMU's own error log is silenced: runs of the mismatch study diverge on purpose, and
    each run's status and message are kept in its :class:`RunOutcome`.
    """
    from threadpoolctl import threadpool_limits

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER.clear()
    _WORKER["blas"] = threadpool_limits(limits=1)
    logging.getLogger("swdelay.fmu").setLevel(logging.CRITICAL)
    if signal_csv:
        from orchestrator.signals import SwitchingSignal

        _WORKER["extended"] = SwitchingSignal.from_csv(signal_csv)


def _cosimulation(scenario):
    """One :class:`CoSimulation` per process, reused for every run."""
    if "cosim" not in _WORKER:
        from fmus.build import build_plant_fmu
        from orchestrator.cosim import CoSimulation

        n, m, p = scenario.plant.dims
        _WORKER["cosim"] = CoSimulation(build_plant_fmu(n, m, p))
    return _WORKER["cosim"]


def _paper():
    return _WORKER.get("paper") or _WORKER.setdefault("paper", load_paper())


def run_case(spec: PaperRun) -> RunOutcome:
    """Run one :class:`PaperRun` through the FMU and reduce it to a :class:`RunOutcome`."""
    base = _paper()
    scenario = base.with_overrides(scenario_overrides(spec, base.controller_delay))
    sig = _WORKER["extended"] if spec.extended else scenario.signal()
    controller = scenario.controller(signal=sig)
    cosim = _cosimulation(scenario)
    start = time.perf_counter()
    result = cosim.run(controller, sig, spec.h, spec.T, start_values=scenario.start_values())
    wall = time.perf_counter() - start
    return summarise(spec, result, wall)


def summarise(spec: PaperRun, result, wall: float) -> RunOutcome:
    """Reduce a :class:`SimulationResult` to J over [0, 10], the stability verdict, a df."""
    from orchestrator.results import SimulationResult

    rows = int(round(PAPER_T / spec.h)) + 1
    head = SimulationResult(result.df.iloc[:rows], result.attrs, result.status)
    reached = len(head.df) == rows
    own, other = ("trapezoid", "exact") if spec.discretization == "compat" else \
        ("exact", "trapezoid")
    J = head.cost(own, partial=True) if reached else math.inf
    J_other = head.cost(other, partial=True) if reached and own == "exact" else math.nan
    decay = decay_ratio(result.time, result.x, spec.T) if result.ok else math.inf
    stable = bool(result.ok and is_stable(result.time, result.x, spec.T))
    df = None
    if spec.keep:
        from orchestrator.figures import downsample

        df = downsample(result.df, 2500)
    return RunOutcome(spec, result.status, float(J), float(J_other), decay, stable, wall, df,
                      result.message)


def published_row(controller: str, dwell: bool, h: float) -> dict:
    """J and the trajectory of :mod:`orchestrator.published` for one Table 1 row."""
    from orchestrator.published import simulate_published

    scenario = _paper()
    K = scenario.gains()
    A_bar, B_bar, K_bar = scenario.averages(K)
    D, T = scenario.plant.D, PAPER_T
    n_extra = int(round((T + D) / h)) + 2
    sigma = scenario.signal().modes_on_grid(h, n_extra)
    run = simulate_published(scenario.plant.A, scenario.plant.B, K, sigma,
                             controller=controller, D=D, h=h, T=T,
                             tau_d=scenario.signal_config.tau_d,
                             x0=np.array(scenario.plant.x0), use_dwell_time=dwell,
                             A_bar=A_bar, B_bar=B_bar, K_bar=K_bar)
    return {"controller": controller, "dwell": dwell, "J": run.cost(), "x": run.x}


# ----------------------------------------------------------------------------- resume cache


class RunCache:
    """Finished outcomes in ``folder``, keyed by the content of what was run.

    The key is the SHA-256 of the run's :class:`PaperRun` fields (``keep`` aside), the
    ``context`` (the paper scenario, the extended signal, the package version: everything
    else a run depends on) and nothing else, so an entry is reused only for exactly the run
    it describes. Each entry is ``<key>.json`` (the scalars) plus ``<key>.parquet`` (the
    downsampled run, for runs kept for the figures), written to a temporary name and renamed,
    so an interrupted write leaves no entry. An entry that cannot be read is ignored (with
    a warning naming it) and the run is simulated again.
    """

    def __init__(self, folder, context: dict):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._context = json.dumps(context, sort_keys=True, default=str)
        self.hits = 0

    def key(self, spec: PaperRun) -> str:
        """The content key of a run."""
        fields = asdict(replace(spec, keep=False))
        text = json.dumps({"run": fields, "context": self._context}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:32]

    def get(self, spec: PaperRun) -> RunOutcome | None:
        """The stored outcome of ``spec`` (with its df when ``spec.keep``), or None."""
        key = self.key(spec)
        meta, frame = self.folder / f"{key}.json", self.folder / f"{key}.parquet"
        if not meta.is_file() or (spec.keep and not frame.is_file()):
            return None
        try:
            raw = json.loads(meta.read_text())
            df = pd.read_parquet(frame) if frame.is_file() else None
            outcome = RunOutcome(spec=replace(spec, keep=df is not None), df=df,
                                 **{k: raw[k] for k in ("status", "J", "J_other", "decay",
                                                        "stable", "wall", "message")})
        except (OSError, ValueError, KeyError, TypeError) as exc:
            log.warning("ignoring unreadable cached run %s (%s); running it again", meta, exc)
            return None
        self.hits += 1
        return outcome

    def put(self, outcome: RunOutcome) -> None:
        """Store an outcome atomically."""
        key = self.key(outcome.spec)
        if outcome.df is not None:
            tmp = self.folder / f".{key}.parquet.tmp"
            outcome.df.to_parquet(tmp, index=False)
            os.replace(tmp, self.folder / f"{key}.parquet")
        scalars = {k: getattr(outcome, k) for k in ("status", "J", "J_other", "decay",
                                                    "stable", "wall", "message")}
        tmp = self.folder / f".{key}.json.tmp"
        tmp.write_text(json.dumps(scalars))
        os.replace(tmp, self.folder / f"{key}.json")


# ----------------------------------------------------------------------------- running


def open_pool(workers: int, signal_csv: str | None) -> ProcessPoolExecutor:
    """The worker pool (:func:`worker_init` in every process)."""
    return ProcessPoolExecutor(workers, initializer=worker_init, initargs=(signal_csv,))


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what is queued and terminate the workers at once (for Ctrl-C)."""
    pool.shutdown(wait=False, cancel_futures=True)
    for child in multiprocessing.active_children():
        child.terminate()


class Runner:
    """Run specs on a process pool, each configuration once, with a progress bar per batch.

    Parameters
    ----------
    pool : concurrent.futures.Executor
        Runs :func:`run_case` and the jobs of :meth:`map`.
    progress : bool
        Show a tqdm bar on stderr for each batch; its total is the batch size, fixed when
        the batch starts.
    cache : RunCache, optional
        Finished runs to reuse, and where new ones are stored.
    """

    def __init__(self, pool, progress: bool = False, cache: RunCache | None = None):
        self.pool, self.progress, self.cache = pool, progress, cache
        self.outcomes: dict[PaperRun, RunOutcome] = {}
        self.simulated = 0

    def _known(self, spec: PaperRun) -> RunOutcome | None:
        hit = self.outcomes.get(replace(spec, keep=False))
        if hit is not None and (not spec.keep or hit.df is not None):
            return hit
        if self.cache is not None:
            hit = self.cache.get(spec)
            if hit is not None:
                self.outcomes[replace(spec, keep=False)] = hit
        return hit

    def run(self, specs: Sequence[PaperRun], desc: str = "runs") -> list[RunOutcome]:
        """Return the outcome of every spec, simulating the ones not known yet."""
        todo: dict[PaperRun, PaperRun] = {}
        for spec in specs:
            if self._known(spec) is None:
                key = replace(spec, keep=False)
                todo[key] = spec if spec.keep else todo.get(key, spec)
        longest = sorted(todo.values(), key=lambda s: -s.T / s.h)
        for outcome in self._collect([(run_case, (s,)) for s in longest], desc):
            self.outcomes[replace(outcome.spec, keep=False)] = outcome
            self.simulated += 1
            if self.cache is not None:
                self.cache.put(outcome)
        return [self._known(s) for s in specs]

    def map(self, jobs: Iterable[tuple[Callable, tuple]], desc: str = "jobs") -> list:
        """Run ``fn(*args)`` for every ``(fn, args)`` on the pool; results in order."""
        return list(self._collect(list(jobs), desc))

    def submit(self, fn: Callable, *args):
        """Submit one job without a progress bar; return its future."""
        return self.pool.submit(fn, *args)

    def _collect(self, jobs: list, desc: str):
        if not jobs:
            return
        from tqdm import tqdm

        futures = [self.pool.submit(fn, *args) for fn, args in jobs]
        with tqdm(total=len(futures), desc=desc, unit="run", disable=not self.progress,
                  dynamic_ncols=True, leave=False) as bar:
            for fut in futures:
                yield fut.result()
                bar.update(1)
