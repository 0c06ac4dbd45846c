"""`swdelay reproduce`: the paper's Section 4 end to end, with figures and a report.

One call of :func:`reproduce` runs, on the shipped ``paper`` scenario,

- Table 1 (J of (141)) for U1 and U2 with and without dwell knowledge and the exact
  predictor (18), in the published discretisation (``compat``: Euler FMU, left-rule
  controllers, trapezoid J, h = 1e-3) and in the exact one (exact FMU, exact controllers,
  exact J) at several steps h, to show convergence; plus a consistency check of the compat
  pipeline against the NumPy transcription :mod:`orchestrator.published`;
- the Theorem 1 and 2 constants, as the published script computes them and as the paper
  defines them;
- the delay-mismatch study: J and a stability verdict for true delays D around the
  controller's D_c, with the implementable (``history="own"``) and the published
  (``history="published"``) alignment of the controls, and the stability margins by
  bisection;

and writes ``table1.csv``, ``theory.json``, ``mismatch.csv``, ``mismatch_margin.csv``,
``mismatch_signal.csv``, ``figures/*.png|svg`` and ``report.md`` into the output folder.
Every configuration is simulated once; the runs go to a pool of worker processes.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.results import decay_ratio
from swdelay.constants import HISTORIES

log = logging.getLogger(__name__)

#: The paper's Table 1, keyed by (controller, dwell knowledge).
PAPER_J = {("U1", True): 368.0, ("U1", False): 834.0, ("U2", True): 383.0,
           ("U2", False): 781.0, ("exact", True): 232.0}
#: The rows of Table 1 in the paper's order.
TABLE_ROWS = tuple(PAPER_J)
#: The paper's horizon: J is always the integral over [0, PAPER_T].
PAPER_T = 10.0
#: Stability criterion: max |x| over the last quarter of the horizon must be below this
#: fraction of max |x| over its second quarter (see :func:`decay_ratio`).
STABLE_RATIO = 0.5
TABLE_COLUMNS = ["controller", "dwell_knowledge", "discretization", "h", "J", "paper_J"]
MARGIN_COLUMNS = ["controller", "history", "margin_low", "margin_high"]
MISMATCH_CONTROLLERS = ("U1", "U2", "exact")


# ----------------------------------------------------------------------------- plans


@dataclass(frozen=True)
class Plan:
    """What a reproduction runs: steps, mismatch grid, horizons, bisection resolution.

    Attributes
    ----------
    compat_h : float
        Step of the published scheme (the scripts use 1e-3).
    exact_h : tuple of float
        Steps of the exact discretisation, coarse to fine.
    ratios : tuple of float
        D / D_c on the mismatch grid (the nominal 1.0 is always included).
    mismatch_h : float
        Step of the mismatch runs.
    mismatch_T : float
        Horizon of the mismatch runs (the stability verdict needs more than 10 s).
    check_T : float or None
        Horizon of the check: both ends of the final bisection brackets are run again
        with this longer horizon, to show whether the verdicts depend on it ...
    check_histories : tuple of str
        ... for the searches with these history alignments.
    bisection_tol : float
        Bisection stops when the bracket is at most this wide, relative to D_c ...
    bisection_rel : float
        ... or at most this fraction of the margin found (see :class:`MarginSearch`).
    margin_cap : float
        The search for an instability stops at D = (1 +- margin_cap) D_c; a margin equal
        to the cap means "stable over the whole searched range".
    seed : int
        Seed of the random dwell-admissible continuation of the paper's signal.
    workers : int
        Worker processes.
    name : str
        ``"full"`` or ``"fast"`` (named in the report).
    """

    compat_h: float = 1e-3
    exact_h: tuple[float, ...] = (1e-3, 5e-4, 2.5e-4)
    ratios: tuple[float, ...] = (0.90, 0.95, 1.0, 1.05, 1.10)
    mismatch_h: float = 1e-3
    mismatch_T: float = 40.0
    check_T: float | None = 70.0
    check_histories: tuple[str, ...] = ("published",)
    bisection_tol: float = 1e-3
    bisection_rel: float = 0.05
    margin_cap: float = 0.2
    seed: int = 20250603
    workers: int = 2
    name: str = "full"


#: The full reproduction.
FULL = Plan()
#: ``--fast``: two exact steps, three mismatch points, a coarse bisection, shorter horizon.
FAST = Plan(exact_h=(1e-3, 5e-4), ratios=(0.95, 1.0, 1.05), mismatch_T=20.0, check_T=None,
            bisection_tol=0.05, bisection_rel=0.0, margin_cap=0.10, name="fast")


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run on the paper scenario.

    Attributes
    ----------
    controller : {"U1", "U2", "exact"}
    dwell : bool
        ``controller.use_dwell_time``.
    discretization : {"exact", "compat"}
        ``compat`` also selects the Euler FMU and the trapezoid J.
    h, T : float
        Step and horizon.
    delay_steps : int or None
        True delay D = delay_steps h of the plant (None: D = D_c).
    history : {"own", "published"}
    extended : bool
        Use the paper's signal continued by the random dwell-admissible signal.
    keep : bool
        Return the recorded DataFrame (downsampled) for the figures.
    """

    controller: str
    dwell: bool = True
    discretization: str = "exact"
    h: float = 1e-3
    T: float = PAPER_T
    delay_steps: int | None = None
    history: str = "own"
    extended: bool = False
    keep: bool = False

    @property
    def label(self) -> str:
        """``"U1"``, ``"U1 no dwell"``, ... as used in figures."""
        return self.controller + ("" if self.dwell else " no dwell")


@dataclass
class RunOutcome:
    """What a worker returns for a :class:`RunSpec`.

    Attributes
    ----------
    spec : RunSpec
    status : str
        The :class:`~orchestrator.results.SimulationResult` status.
    J : float
        J over [0, 10] by the run's own rule (trapezoid for compat, exact otherwise);
        ``inf`` when the run did not reach t = 10.
    J_other : float
        J by the other rule (for the report).
    decay : float
        :func:`decay_ratio` (``inf`` for a run that diverged).
    stable : bool
        ``decay < STABLE_RATIO`` and the run finished.
    wall : float
        Wall-clock seconds of the run.
    df : DataFrame or None
        The (downsampled) recorded run when ``spec.keep``.
    message : str
    """

    spec: RunSpec
    status: str
    J: float
    J_other: float
    decay: float
    stable: bool
    wall: float
    df: pd.DataFrame | None = None
    message: str = ""


# ----------------------------------------------------------------------------- criteria


# ----------------------------------------------------------------------------- bisection


class MarginSearch:
    """Find how far the true delay can move from the nominal one, on one side, stably.

    The search works on whole steps n (D = n h). Starting from the nominal n_c (assumed
    stable), it walks outwards over the given grid points until one is unstable, extends
    the range by doubling the distance (up to ``cap``) while everything is stable, and then
    bisects the bracket [last stable, first unstable] down to ``tol`` steps. The margin is
    the relative distance of the last stable point: a contiguous, conservative margin
    (an unstable point closer to n_c than a stable one ends the walk).

    Use it as a state machine (:meth:`proposals`, :meth:`record`) so that several searches
    can run their simulations in one batch, or through :func:`find_margin`.

    Parameters
    ----------
    nominal : int
        n_c = D_c / h.
    direction : {+1, -1}
        +1 for longer true delays, -1 for shorter ones.
    grid : iterable of int
        Points already planned (any side; the others are ignored).
    cap : int
        Largest distance |n - n_c| searched.
    tol : int
        Final bracket width in steps (>= 1).
    rel_tol : float
        The bracket may also stop at ``rel_tol`` times the margin found (a relative
        resolution for wide margins); 0 for a fixed resolution.
    """

    def __init__(self, nominal: int, direction: int, grid: Iterable[int], cap: int,
                 tol: int = 1, rel_tol: float = 0.0):
        if direction not in (1, -1):
            raise ValueError(f"direction: {direction!r} is not +1 or -1")
        self.nominal, self.direction = int(nominal), direction
        self.cap, self.tol = max(1, int(cap)), max(1, int(tol))
        self.rel_tol = float(rel_tol)
        dist = sorted({direction * (int(g) - self.nominal) for g in grid})
        self._walk = [d for d in dist if 0 < d <= self.cap]
        self.stable_at = 0
        self.unstable_at: int | None = None
        self.results: dict[int, bool] = {}

    @property
    def done(self) -> bool:
        """True when the bracket is resolved or the cap is reached stably."""
        return self._next() is None

    @property
    def censored(self) -> bool:
        """True when no instability was found within the cap."""
        return self.unstable_at is None

    @property
    def margin_steps(self) -> int:
        """|n - n_c| of the last stable point found."""
        return self.stable_at

    @property
    def resolution(self) -> int:
        """The bracket width (steps) at which the bisection stops."""
        return max(self.tol, int(self.rel_tol * self.stable_at))

    def point(self, distance: int) -> int:
        """The step count n at a distance from the nominal on this side."""
        return self.nominal + self.direction * distance

    def _next(self) -> int | None:
        if self.unstable_at is None:
            for d in self._walk:
                if d > self.stable_at:
                    return d
            if self.stable_at >= self.cap:
                return None
            return min(self.cap, max(2 * self.stable_at, self.stable_at + self.tol))
        if self.unstable_at - self.stable_at <= self.resolution:
            return None
        return self.stable_at + (self.unstable_at - self.stable_at) // 2

    def proposals(self, k: int = 1) -> list[int]:
        """Step counts n the search needs next ([] when done).

        Parameters
        ----------
        k : int
            In the bisection phase, up to k points splitting the bracket into k + 1 equal
            parts (a (k+1)-section: fewer rounds when workers would otherwise wait).
        """
        d = self._next()
        if d is None:
            return []
        if self.unstable_at is None or k <= 1:
            return [self.point(d)]
        lo, hi = self.stable_at, self.unstable_at
        inner = sorted({lo + (hi - lo) * i // (k + 1) for i in range(1, k + 1)} - {lo, hi})
        return [self.point(e) for e in inner]

    def record(self, n: int, stable: bool) -> None:
        """Feed the verdict of the run with D = n h."""
        d = self.direction * (int(n) - self.nominal)
        self.results[int(n)] = bool(stable)
        if d <= 0:
            return
        if stable and d > self.stable_at and (self.unstable_at is None or d < self.unstable_at):
            self.stable_at = d
        elif not stable and (self.unstable_at is None or d < self.unstable_at):
            self.unstable_at = d
            below = [self.direction * (m - self.nominal) for m, ok in self.results.items() if ok]
            self.stable_at = max([0] + [e for e in below if 0 < e < d])


def find_margin(is_stable: Callable[[int], bool], nominal: int, direction: int,
                grid: Iterable[int] = (), cap: int = 100, tol: int = 1,
                rel_tol: float = 0.0) -> MarginSearch:
    """Run a :class:`MarginSearch` with a one-delay callable.

    Parameters
    ----------
    is_stable : callable
        ``is_stable(n)`` runs the closed loop with D = n h and returns the verdict.
    nominal, direction, grid, cap, tol, rel_tol
        As for :class:`MarginSearch`.

    Returns
    -------
    MarginSearch
        The finished search (``margin_steps``, ``censored``, ``results``).
    """
    search = MarginSearch(nominal, direction, grid, cap, tol, rel_tol)
    while not search.done:
        for n in search.proposals():
            search.record(n, is_stable(n))
    return search


def run_searches(searches: Sequence[MarginSearch],
                 evaluate: Callable[[list[tuple[int, int]]], list[bool]],
                 slots: int = 1) -> int:
    """Drive several searches in rounds, each round one batch of simulations.

    Parameters
    ----------
    searches : sequence of MarginSearch
    evaluate : callable
        ``evaluate([(search index, n), ...])`` returns the verdicts in the same order.
    slots : int
        Simulations a round may hold without making a worker wait (e.g. twice the
        workers): when fewer searches are active, each proposes more bisection points.

    Returns
    -------
    int
        The number of rounds.
    """
    rounds = 0
    while True:
        active = [i for i, s in enumerate(searches) if not s.done]
        k = max(1, slots // max(1, len(active)))
        batch = [(i, n) for i in active for n in searches[i].proposals(k)]
        if not batch:
            return rounds
        rounds += 1
        for (i, n), verdict in zip(batch, evaluate(batch)):
            searches[i].record(n, verdict)


# ----------------------------------------------------------------------------- scenario


def load_paper():
    """The shipped ``paper`` scenario (:class:`orchestrator.scenario.Scenario`)."""
    from orchestrator.scenario import Scenario

    return Scenario.load("paper")


def extended_signal(base, T: float, seed: int, h: float = 1e-3):
    """The paper's signal continued after its last switch by a random admissible signal.

    The paper's signal ends with mode 1 at t = 14.173 for ever. From that instant on, the
    dwell times are drawn uniformly (whole steps of ``h``) from [tau_d, bar tau_d] and each
    new mode uniformly among the other modes (:meth:`SwitchingSignal.random`), with a fixed
    seed, so the mismatch runs test the switched loop, not mode 1 alone.

    Parameters
    ----------
    base : SwitchingSignal
        The paper's signal.
    T : float
        Horizon to cover (a little more is drawn for the exact predictor's look-ahead).
    seed : int
    h : float
        Grid of the drawn instants.
    """
    from orchestrator.signals import SwitchingSignal

    t_last, m_last = float(base.instants[-1]), int(base.modes[-1])
    tail = SwitchingSignal.random(int(max(base.modes)), 0.9, 3.0, T + 2.0 - t_last,
                                  rng=seed, grid=h, first_mode=m_last)
    instants = np.concatenate([base.instants, np.round(t_last + tail.instants[1:], 9)])
    modes = np.concatenate([base.modes, tail.modes[1:]])
    return SwitchingSignal(instants, modes)


def scenario_overrides(spec: RunSpec, D_c: float) -> dict:
    """``--set`` overrides of the paper scenario for one run."""
    out = {"controller.type": spec.controller, "controller.use_dwell_time": spec.dwell,
           "controller.discretization": spec.discretization,
           "controller.history": spec.history, "controller.delay": D_c,
           "simulation.h": spec.h,
           "simulation.integrator": "euler" if spec.discretization == "compat" else "exact"}
    if spec.delay_steps is not None:
        out["plant.D"] = round(spec.delay_steps * spec.h, 12)
    return out


# ----------------------------------------------------------------------------- workers

_WORKER: dict = {}


def _worker_init(signal_csv: str | None) -> None:
    """Process initialiser: one BLAS thread, the extended signal loaded once.

    The FMU's own error log is silenced in the workers: runs of the mismatch study diverge
    on purpose, and each run's status and message are kept in its :class:`RunOutcome`.
    """
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    logging.getLogger("swdelay.fmu").setLevel(logging.CRITICAL)
    _WORKER.clear()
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


def simulate(spec: RunSpec) -> RunOutcome:
    """Run one :class:`RunSpec` through the FMU and reduce it to a :class:`RunOutcome`."""
    base = _WORKER.get("paper") or _WORKER.setdefault("paper", load_paper())
    scenario = base.with_overrides(scenario_overrides(spec, base.controller_delay))
    signal = _WORKER["extended"] if spec.extended else scenario.signal()
    controller = scenario.controller(signal=signal)
    cosim = _cosimulation(scenario)
    start = time.perf_counter()
    result = cosim.run(controller, signal, spec.h, spec.T,
                       start_values=scenario.start_values())
    wall = time.perf_counter() - start
    return summarise(spec, result, wall)


def summarise(spec: RunSpec, result, wall: float) -> RunOutcome:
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
    df = None
    if spec.keep:
        from orchestrator.figures import downsample

        df = downsample(result.df, 2500)
    return RunOutcome(spec, result.status, float(J), float(J_other), decay,
                      bool(result.ok and decay < STABLE_RATIO), wall, df, result.message)


def simulate_published_row(controller: str, dwell: bool, h: float) -> dict:
    """J and the trajectory of :mod:`orchestrator.published` for one Table 1 row."""
    from orchestrator.published import simulate_published

    scenario = _WORKER.get("paper") or _WORKER.setdefault("paper", load_paper())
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


# ----------------------------------------------------------------------------- running


class Runner:
    """Run specs on a process pool, each configuration once, with a progress bar.

    Parameters
    ----------
    pool : concurrent.futures.Executor
        Runs :func:`simulate` and :func:`simulate_published_row`.
    bar : tqdm-like, optional
        Gets ``total`` increased and ``update(1)`` per finished run.
    """

    def __init__(self, pool, bar=None):
        self.pool, self.bar = pool, bar
        self.outcomes: dict[RunSpec, RunOutcome] = {}

    def _cached(self, spec: RunSpec) -> RunOutcome | None:
        hit = self.outcomes.get(replace(spec, keep=False))
        return hit if hit is not None and (not spec.keep or hit.df is not None) else None

    def run(self, specs: Sequence[RunSpec]) -> list[RunOutcome]:
        """Return the outcome of every spec, simulating the ones not run yet."""
        todo = {}
        for spec in specs:
            if self._cached(spec) is None:
                key = replace(spec, keep=False)
                todo[key] = todo.get(key, spec) if not spec.keep else spec
        longest = sorted(todo.values(), key=lambda s: -s.T / s.h)
        futures = [self.pool.submit(simulate, s) for s in longest]
        self._grow(len(futures))
        for fut in futures:
            outcome = fut.result()
            self.outcomes[replace(outcome.spec, keep=False)] = outcome
            self._tick(outcome.spec.label)
        return [self._cached(s) for s in specs]

    def call(self, fn, *args):
        """Submit another job (counted by the progress bar); return its future."""
        self._grow(1)
        fut = self.pool.submit(fn, *args)
        fut.add_done_callback(lambda _: self._tick(getattr(fn, "__name__", "job")))
        return fut

    def _grow(self, k: int) -> None:
        if self.bar is not None and k:
            self.bar.total = (self.bar.total or 0) + k
            self.bar.refresh()

    def _tick(self, label: str) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(label, refresh=False)
            self.bar.update(1)


def table_specs(plan: Plan) -> list[RunSpec]:
    """The Table 1 runs: compat at ``plan.compat_h`` and exact at every ``plan.exact_h``."""
    specs = []
    for ctrl, dwell in TABLE_ROWS:
        specs.append(RunSpec(ctrl, dwell, "compat", plan.compat_h, keep=True))
        for h in plan.exact_h:
            specs.append(RunSpec(ctrl, dwell, "exact", h, keep=h == plan.exact_h[0]))
    return specs


def mismatch_spec(plan: Plan, controller: str, history: str, n: int, N_c: int,
                  keep: bool = False) -> RunSpec:
    """One mismatch run (U1/U2 with dwell knowledge or exact, D = n h, extended signal)."""
    return RunSpec(controller, True, "exact", plan.mismatch_h, plan.mismatch_T,
                   delay_steps=n, history="own" if n == N_c else history, extended=True,
                   keep=keep)


def grid_steps(plan: Plan, N_c: int) -> list[int]:
    """The mismatch grid in whole steps, nominal included."""
    return sorted({int(round(r * N_c)) for r in plan.ratios} | {N_c})


def mismatch_grid_specs(plan: Plan, N_c: int) -> list[RunSpec]:
    """Every grid point for every controller and history; the +-5% runs keep their data."""
    shown = {int(round(0.95 * N_c)), int(round(1.05 * N_c)), N_c}
    return [mismatch_spec(plan, c, hist, n, N_c, keep=n in shown)
            for c in MISMATCH_CONTROLLERS for hist in HISTORIES for n in grid_steps(plan, N_c)]


def margin_searches(plan: Plan, N_c: int) -> dict[tuple[str, str, int], MarginSearch]:
    """One :class:`MarginSearch` per controller, history and side."""
    grid = grid_steps(plan, N_c)
    cap = int(round(plan.margin_cap * N_c))
    tol = max(1, int(round(plan.bisection_tol * N_c)))
    return {(c, hist, d): MarginSearch(N_c, d, grid, cap, tol, plan.bisection_rel)
            for c in MISMATCH_CONTROLLERS for hist in HISTORIES for d in (-1, 1)}


def horizon_check(runner: Runner, plan: Plan, N_c: int, searches: Mapping) -> pd.DataFrame:
    """Run both ends of every final bracket again with the horizon ``plan.check_T``.

    Returns
    -------
    DataFrame
        ``controller, history, side, ratio, decay_T, stable_T, decay_check, stable_check``
        (empty without ``check_T``).
    """
    cols = ["controller", "history", "side", "ratio", "decay_T", "stable_T", "decay_check",
            "stable_check"]
    if not plan.check_T:
        return pd.DataFrame(columns=cols)
    points = [(key, search.point(d)) for key, search in searches.items()
              if key[1] in plan.check_histories
              for d in (search.stable_at, search.unstable_at) if d]
    base = runner.run([mismatch_spec(plan, k[0], k[1], n, N_c) for k, n in points])
    longer = replace(plan, mismatch_T=plan.check_T)
    check = runner.run([mismatch_spec(longer, k[0], k[1], n, N_c) for k, n in points])
    rows = [{"controller": k[0], "history": k[1], "side": "low" if k[2] < 0 else "high",
             "ratio": n / N_c, "decay_T": a.decay, "stable_T": a.stable,
             "decay_check": b.decay, "stable_check": b.stable}
            for (k, n), a, b in zip(points, base, check)]
    return pd.DataFrame(rows, columns=cols)


def search_margins(runner: Runner, plan: Plan, N_c: int) -> dict:
    """Run every margin search, one batch of simulations per bisection round."""
    searches = margin_searches(plan, N_c)
    keys = list(searches)

    def evaluate(batch):
        specs = [mismatch_spec(plan, keys[i][0], keys[i][1], n, N_c) for i, n in batch]
        return [o.stable for o in runner.run(specs)]

    run_searches([searches[k] for k in keys], evaluate, slots=plan.workers)
    return searches


# ----------------------------------------------------------------------------- tables


def table1(outcomes: Iterable[RunOutcome]) -> pd.DataFrame:
    """``table1.csv``: one row per Table 1 configuration, discretisation and step."""
    rows = [{"controller": o.spec.controller, "dwell_knowledge": o.spec.dwell,
             "discretization": o.spec.discretization, "h": o.spec.h, "J": o.J,
             "paper_J": PAPER_J[(o.spec.controller, o.spec.dwell)]}
            for o in outcomes]
    order = {key: i for i, key in enumerate(TABLE_ROWS)}
    df = pd.DataFrame(rows, columns=TABLE_COLUMNS)
    df["_row"] = [order[(c, d)] for c, d in zip(df["controller"], df["dwell_knowledge"])]
    df["_disc"] = (df["discretization"] == "exact").astype(int)
    df = df.sort_values(["_row", "_disc", "h"], ascending=[True, True, False])
    return df.drop(columns=["_row", "_disc"]).reset_index(drop=True)


def consistency(compat: Mapping[tuple[str, bool], RunOutcome],
                published: Mapping[tuple[str, bool], dict]) -> pd.DataFrame:
    """Compat pipeline (real FMU) against :mod:`orchestrator.published`, per row.

    Returns
    -------
    DataFrame
        ``controller, dwell_knowledge, J_fmu, J_published, rel_diff, max_abs_dx`` (the
        state difference on the recorded grid points).
    """
    rows = []
    for key in TABLE_ROWS:
        out, pub = compat[key], published[key]
        df = out.df
        idx = np.rint(df["time"].to_numpy() / out.spec.h).astype(int)
        x_fmu = df[[c for c in df.columns if c.startswith("x[")]].to_numpy()
        dx = float(np.max(np.abs(x_fmu - pub["x"][idx])))
        rows.append({"controller": key[0], "dwell_knowledge": key[1], "J_fmu": out.J,
                     "J_published": pub["J"], "rel_diff": abs(out.J - pub["J"]) / pub["J"],
                     "max_abs_dx": dx})
    return pd.DataFrame(rows)


def mismatch_table(outcomes: Iterable[RunOutcome], N_c: int, D_c: float) -> pd.DataFrame:
    """``mismatch.csv``: every mismatch run (the nominal one under both histories)."""
    rows = []
    for o in outcomes:
        s = o.spec
        hists = HISTORIES if s.delay_steps == N_c else (s.history,)
        for hist in hists:
            rows.append({"controller": s.controller, "history": hist, "D_c": D_c,
                         "D": round(s.delay_steps * s.h, 12),
                         "ratio": round(s.delay_steps / N_c, 12), "J": o.J,
                         "stable": o.stable, "decay_ratio": o.decay, "status": o.status,
                         "h": s.h, "T": s.T})
    df = pd.DataFrame(rows)
    order = {c: i for i, c in enumerate(MISMATCH_CONTROLLERS)}
    df["_c"] = df["controller"].map(order)
    df = df.sort_values(["_c", "history", "ratio"]).drop(columns="_c")
    return df.drop_duplicates(["controller", "history", "D"]).reset_index(drop=True)


def margin_table(searches: Mapping[tuple[str, str, int], MarginSearch], nominal_stable:
                 Mapping[str, bool]) -> pd.DataFrame:
    """``mismatch_margin.csv``: relative margins ``(n_c - n_low) / n_c``, ``(n_high - n_c) / n_c``.

    NaN when the nominal loop itself fails the stability criterion.
    """
    rows = []
    for c in MISMATCH_CONTROLLERS:
        for hist in HISTORIES:
            lo, hi = searches[(c, hist, -1)], searches[(c, hist, 1)]
            ok = nominal_stable[c]
            rows.append({"controller": c, "history": hist,
                         "margin_low": lo.margin_steps / lo.nominal if ok else math.nan,
                         "margin_high": hi.margin_steps / hi.nominal if ok else math.nan})
    return pd.DataFrame(rows, columns=MARGIN_COLUMNS)


def theory_constants(scenario) -> dict:
    """Theorem 1 and 2 constants, ``{"published": {...}, "exact": {...}}``.

    Each entry has ``epsilon``, ``epsilon_bar``, ``epsilon_star``, ``epsilon_bar_star``,
    ``tau_d_star``, ``tau_bar_d_star``, whether the conditions hold, and the full
    certificates under ``theorem1`` and ``theorem2``.
    """
    from controllers.theory import certificate_u1, certificate_u2

    A, B, K = scenario.plant.A, scenario.plant.B, scenario.gains()
    A_bar, B_bar, K_bar = scenario.averages(K)
    Q = np.array(scenario.design.Q, dtype=float)
    sc = scenario.signal_config
    kw = {"delay": scenario.plant.D, "tau_d": sc.tau_d, "tau_d_max": sc.tau_bar_d}
    out = {}
    for method in ("published", "exact"):
        c1 = certificate_u1(A, B, K, A_bar, B_bar, K_bar, Q, method=method, **kw)
        c2 = certificate_u2(A, B, K, Q, method=method, **kw)
        out[method] = {"epsilon": c1.epsilon, "epsilon_bar": c2.epsilon,
                       "epsilon_star": c1.epsilon_star, "epsilon_bar_star": c2.epsilon_star,
                       "tau_d_star": c1.tau_d_star, "tau_bar_d_star": c2.tau_d_star,
                       "tau_d": sc.tau_d, "theorem1_holds": c1.holds,
                       "theorem2_holds": c2.holds, "theorem1": c1.to_dict(),
                       "theorem2": c2.to_dict()}
    return out


# ----------------------------------------------------------------------------- driver


@dataclass
class Reproduction:
    """Everything :func:`reproduce` computed (also what the report is written from).

    Attributes
    ----------
    out : pathlib.Path
    plan : Plan
    table : DataFrame
        ``table1.csv``.
    consistency : DataFrame
        See :func:`consistency`.
    theory : dict
        ``theory.json``.
    mismatch, margins : DataFrame
        ``mismatch.csv`` and ``mismatch_margin.csv``.
    searches : dict
        The finished :class:`MarginSearch` per (controller, history, side).
    outcomes : dict
        Every :class:`RunOutcome` by spec (``keep=False``).
    N_c : int
        D_c / h of the mismatch runs.
    figures : list of str
        Figure stems written under ``figures/``.
    loop_gains : dict
        :func:`loop_gains` of the scenario.
    check : DataFrame
        :func:`horizon_check`.
    timings : dict
        Wall-clock seconds per phase and in total.
    """

    out: Path
    plan: Plan
    table: pd.DataFrame = None
    consistency: pd.DataFrame = None
    theory: dict = field(default_factory=dict)
    mismatch: pd.DataFrame = None
    margins: pd.DataFrame = None
    searches: dict = field(default_factory=dict)
    outcomes: dict = field(default_factory=dict)
    N_c: int = 0
    figures: list = field(default_factory=list)
    loop_gains: dict = field(default_factory=dict)
    check: pd.DataFrame = None
    timings: dict = field(default_factory=dict)

    def outcome(self, spec: RunSpec) -> RunOutcome:
        """The outcome of a spec (``keep`` ignored)."""
        return self.outcomes[replace(spec, keep=False)]


def _prepare_fmu(scenario) -> Path:
    """Build (or find in the cache) the plant FMU once, before the workers start."""
    from fmus.build import build_plant_fmu

    n, m, p = scenario.plant.dims
    return Path(build_plant_fmu(n, m, p))


def _progress_bar(enabled: bool):
    from tqdm import tqdm

    return tqdm(total=0, unit="run", disable=not enabled, dynamic_ncols=True,
                desc="reproduce", smoothing=0.05)


def reproduce(out, plan: Plan = FULL, progress: bool = True) -> Reproduction:
    """Run the whole reproduction and write every file into ``out``.

    Parameters
    ----------
    out : path-like
        Output folder (created); ``figures/`` goes inside.
    plan : Plan
        :data:`FULL` or :data:`FAST` (or your own).
    progress : bool
        Show a tqdm progress bar on stderr.

    Returns
    -------
    Reproduction
    """
    start = time.perf_counter()
    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    repro = Reproduction(out=out, plan=plan)
    scenario = load_paper()
    _prepare_fmu(scenario)
    repro.N_c = int(round(scenario.controller_delay / plan.mismatch_h))
    signal_csv = out / "mismatch_signal.csv"
    horizon = max(plan.mismatch_T, plan.check_T or 0.0)
    extended_signal(scenario.signal(), horizon, plan.seed).to_csv(signal_csv)
    with _progress_bar(progress) as bar, ProcessPoolExecutor(
            plan.workers, initializer=_worker_init, initargs=(str(signal_csv),)) as pool:
        runner = Runner(pool, bar)
        _run_everything(repro, runner, scenario)
        repro.outcomes = runner.outcomes
        repro.timings["simulations"] = time.perf_counter() - start
        t0 = time.perf_counter()
        write_outputs(repro, runner)
        repro.timings["files_and_figures"] = time.perf_counter() - t0
    repro.timings["total"] = time.perf_counter() - start
    write_report(repro)
    return repro


def _run_everything(repro: Reproduction, runner: Runner, scenario) -> None:
    """Table 1, the published oracle, the mismatch grid, then the bisections."""
    plan, N_c = repro.plan, repro.N_c
    published = {key: runner.call(simulate_published_row, key[0], key[1], plan.compat_h)
                 for key in TABLE_ROWS}
    t0 = time.perf_counter()
    tspecs, mspecs = table_specs(plan), mismatch_grid_specs(plan, N_c)
    outcomes = runner.run(tspecs + mspecs)
    repro.table = table1(outcomes[:len(tspecs)])
    compat = {(o.spec.controller, o.spec.dwell): o for o in outcomes[:len(tspecs)]
              if o.spec.discretization == "compat"}
    repro.consistency = consistency(compat, {k: f.result() for k, f in published.items()})
    repro.timings["table_and_grid"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    repro.searches = search_margins(runner, plan, N_c)
    repro.timings["bisection"] = time.perf_counter() - t0
    repro.check = horizon_check(runner, plan, N_c, repro.searches)
    mism = [o for s, o in runner.outcomes.items() if s.extended and s.T == plan.mismatch_T]
    repro.mismatch = mismatch_table(mism, N_c, scenario.controller_delay)
    nominal = {c: runner.outcomes[replace(mismatch_spec(plan, c, "own", N_c, N_c))].stable
               for c in MISMATCH_CONTROLLERS}
    repro.margins = margin_table(repro.searches, nominal)
    repro.theory = theory_constants(scenario)
    repro.loop_gains = loop_gains(scenario)


def write_outputs(repro: Reproduction, runner: Runner | None = None) -> None:
    """Write the CSV and JSON files and the figures (drawn by ``runner``'s workers)."""
    out = repro.out
    repro.table.to_csv(out / "table1.csv", index=False, float_format="%.10g")
    repro.mismatch.to_csv(out / "mismatch.csv", index=False, float_format="%.10g")
    repro.margins.to_csv(out / "mismatch_margin.csv", index=False, float_format="%.6g")
    (out / "theory.json").write_text(json.dumps(_json_clean(repro.theory), indent=2) + "\n")
    repro.figures = write_figures(repro, runner)


def _json_clean(obj):
    if isinstance(obj, dict):
        return {k: _json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


# ----------------------------------------------------------------------------- figures

_FIG_TITLES = {("U1", True): ("fig5_U1", "U1, average predictor (4)-(7) (Fig. 5)"),
               ("U2", True): ("fig6_U2", "U2, averaging of predictors (10)-(12) (Fig. 6)"),
               ("U1", False): ("fig7_U1_no_dwell", "U1 without dwell knowledge, "
                               r"$\tau(t) = 0$ (Fig. 7)"),
               ("U2", False): ("fig8_U2_no_dwell", "U2 without dwell knowledge, "
                               r"$\tau(t) = 0$ (Fig. 8)"),
               ("exact", True): ("fig9_exact", "Exact predictor feedback (18) (Fig. 9)")}


def figure_jobs(repro: Reproduction) -> list[tuple[str, str, tuple]]:
    """Every figure as ``(stem, builder in orchestrator.figures, args)``, in report order."""
    plan = repro.plan
    runs = {key: repro.outcome(RunSpec(key[0], key[1], "exact", plan.exact_h[0])).df
            for key in TABLE_ROWS}
    u1 = runs[("U1", True)]
    jobs = [("fig3_tau", "tau_figure", (u1, 0.9)), ("fig4_sigma", "sigma_figure", (u1,))]
    for key, (name, title) in _FIG_TITLES.items():
        J = _table_J(repro.table, key, "exact", plan.exact_h[0])
        jobs.append((name, "response_figure", (runs[key], f"{title}: J = {J:.2f}")))
    jobs.append(("comparison", "comparison_figure",
                 ({_label(k): runs[k] for k in TABLE_ROWS}, _cost_series(repro))))
    jobs.append(("convergence", "convergence_figure", (repro.table,)))
    return jobs + _mismatch_figure_jobs(repro)


def draw_figure(folder: str, name: str, builder: str, args: tuple) -> str:
    """Build one figure with ``orchestrator.figures.<builder>(*args)`` and save it."""
    from orchestrator import figures

    figures.save_figure(getattr(figures, builder)(*args), folder, name)
    return name


def write_figures(repro: Reproduction, runner: Runner | None = None) -> list[str]:
    """Write every figure (PNG and SVG) into ``out/figures``; return the stems in order.

    With a ``runner`` the figures are drawn by its worker processes.
    """
    folder = str(repro.out / "figures")
    jobs = figure_jobs(repro)
    if runner is None:
        return [draw_figure(folder, *job) for job in jobs]
    futures = [runner.call(draw_figure, folder, *job) for job in jobs]
    return [f.result() for f in futures]


def _label(key: tuple[str, bool]) -> str:
    return key[0] + ("" if key[1] else " no dwell")


def _table_J(table: pd.DataFrame, key, disc: str, h: float) -> float:
    sel = table[(table["controller"] == key[0]) & (table["dwell_knowledge"] == key[1])
                & (table["discretization"] == disc) & np.isclose(table["h"], h)]
    return float(sel["J"].iloc[0]) if len(sel) else math.nan


def _cost_series(repro: Reproduction) -> dict:
    plan = repro.plan
    fine = plan.exact_h[-1]
    return {"paper (Table 1)": {_label(k): PAPER_J[k] for k in TABLE_ROWS},
            f"compat, h = {plan.compat_h:g}": {_label(k): _table_J(repro.table, k, "compat",
                                                                   plan.compat_h)
                                               for k in TABLE_ROWS},
            f"exact, h = {fine:g}": {_label(k): _table_J(repro.table, k, "exact", fine)
                                     for k in TABLE_ROWS}}


def _mismatch_figure_jobs(repro: Reproduction) -> list[tuple[str, str, tuple]]:
    plan, N_c = repro.plan, repro.N_c
    jobs, norms = [], {}
    for hist in HISTORIES:
        runs = {}
        for c in MISMATCH_CONTROLLERS:
            for r in (0.95, 1.05):
                spec = mismatch_spec(plan, c, hist, int(round(r * N_c)), N_c)
                df = repro.outcome(spec).df
                runs[(c, r)] = df.iloc[:int(np.searchsorted(df["time"], PAPER_T)) + 1]
                norms.setdefault((c, r), {})[hist] = df
        jobs.append((f"mismatch_responses_{hist}", "mismatch_response_figure",
                     (runs, f'Delay mismatch +-5 %, history="{hist}" (Fig. 10 equivalent)')))
    jobs.append(("mismatch_norms", "mismatch_norm_figure",
                 (norms, f"|X(t)| over the mismatch horizon T = {plan.mismatch_T:g} s")))
    jobs.append(("mismatch_cost", "mismatch_cost_figure", (repro.mismatch, repro.margins)))
    return jobs


# ----------------------------------------------------------------------------- report


def _md_table(header: Sequence[str], rows: Iterable[Sequence]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def _pct(a: float, b: float) -> str:
    return f"{100 * (a - b) / b:+.2f} %" if math.isfinite(a) and b else "n/a"


def _g(v: float, fmt: str = ".2f") -> str:
    return format(v, fmt) if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"


def _j(J: float) -> str:
    """J with one decimal, or in e-notation when the run blew up."""
    if not math.isfinite(J):
        return "inf"
    return f"{J:.1f}" if abs(J) < 1e6 else f"{J:.2e}"


def _table1_section(repro: Reproduction) -> str:
    plan, t = repro.plan, repro.table
    hs = plan.exact_h
    header = ["controller", "paper J", f"compat h={plan.compat_h:g}", "vs paper"] + \
        [f"exact h={h:g}" for h in hs] + ["compat vs exact (finest h)"]
    rows = []
    for key in TABLE_ROWS:
        comp = _table_J(t, key, "compat", plan.compat_h)
        ex = [_table_J(t, key, "exact", h) for h in hs]
        rows.append([_label(key), _g(PAPER_J[key], ".0f"), _g(comp), _pct(comp, PAPER_J[key])]
                    + [_g(v) for v in ex] + [_pct(comp, ex[-1])])
    compat_err = max(abs(_table_J(t, k, "compat", plan.compat_h) - PAPER_J[k]) / PAPER_J[k]
                     for k in TABLE_ROWS)
    cons = repro.consistency
    conv = []
    if len(hs) >= 2:
        for key in (("U1", True), ("U2", True)):
            a, b = _table_J(t, key, "exact", hs[-2]), _table_J(t, key, "exact", hs[-1])
            conv.append(f"{_label(key)}: {abs(a - b) / b * 100:.3f} %")
    u2nd = _table_J(t, ("U2", False), "compat", plan.compat_h)
    text = [
        "## 1. Table 1: the cost J of (141)",
        "",
        "`compat` is the published scheme run through the real FMU: the FMU's forward-Euler "
        "integrator (`simulation.integrator=euler`), the controllers' left-rule "
        "discretisation (`controller.discretization=compat`) and J by the scripts' "
        "trapezoid rule. `exact` is the default pipeline: the FMU integrates each piece of "
        "held input exactly, the controllers use matrix exponentials and exact input "
        "integrals, and J is integrated exactly between grid points "
        "(`SimulationResult.cost(method=\"exact\")`). The exact predictor knows the whole "
        "switching signal, so its `dwell_knowledge` entry in `table1.csv` is `True`.",
        "",
        _md_table(header, rows),
        "",
        f"- **compat vs the paper**: every row is within {100 * compat_err:.2f} % of the "
        "printed Table 1 (the target was 0.5 %).",
        f"- **compat FMU pipeline vs `orchestrator.published`** (the NumPy transcription of "
        f"the MATLAB scripts): largest relative difference in J "
        f"{cons['rel_diff'].max():.2e}, largest state difference on the grid "
        f"{cons['max_abs_dx'].max():.2e}; the FMU, the compat controllers and the "
        "trapezoid J reproduce the published algorithm to rounding.",
    ]
    if conv:
        text.append(f"- **exact J converges**: relative change from h = {hs[-2]:g} to "
                    f"h = {hs[-1]:g}: " + "; ".join(conv) + " (target < 0.3 %).")
    text += [
        _accuracy_note(repro),
        _u2_no_dwell_note(u2nd, repro),
    ]
    return "\n".join(text)


def _accuracy_note(repro: Reproduction) -> str:
    """How far the published scheme at h = 1e-3 is from the converged values, and why."""
    plan, t = repro.plan, repro.table
    lam = repro.loop_gains.get("max_eig", math.nan)
    g = repro.loop_gains.get("U1", math.nan)
    return (
        f"- **accuracy of the published scheme at h = {plan.compat_h:g}**: the last column "
        "compares the published numbers with the converged exact ones. The scheme is first "
        f"order: forward Euler on open-loop unstable modes (eigenvalues up to {lam:.2f} 1/s) "
        "and left Riemann sums that read the current control as 0 and count the end point "
        "u_{k-N+n_tau} of (7) again in (4)/(12). The predictor multiplies any error of its "
        f"input integral by about |K_bar e^{{A_bar D_c}} B_bar| = {g:.0f} (see Section 3), "
        f"so one extra term h u in the sums shifts the control by about {g:.0f} h = "
        f"{g * plan.compat_h:.2f} of a control sample. " + _who_moves(repro) + " "
        "Table 1's three significant digits are therefore digits of "
        "the published scheme at h = 1e-3 rather than of the continuous-time closed loop. "
        + _ranking_sentence(t, plan))


def _who_moves(repro: Reproduction) -> str:
    plan, t = repro.plan, repro.table
    gap = {k: abs(_table_J(t, k, "compat", plan.compat_h) / _table_J(t, k, "exact",
                                                                      plan.exact_h[-1]) - 1)
           for k in TABLE_ROWS}
    order = sorted(gap, key=gap.get, reverse=True)
    if set(order[:2]) == {("U1", True), ("U2", True)} and \
            set(order[-2:]) == {("U2", False), ("exact", True)}:
        return ("Consistently, the rows whose sums carry the double-counted end point at "
                "every step (U1 and U2 with dwell knowledge) move most, and U2 without dwell "
                "knowledge (no (7) sum in the script) and the exact predictor move least.")
    return ("The rows move by different amounts (largest: "
            + ", ".join(f"{_label(k)} {100 * gap[k]:.1f} %" for k in order) + ").")


def _u2_no_dwell_note(u2nd: float, repro: Reproduction) -> str:
    """The U2-without-dwell row, stated from the numbers of this run."""
    pub = repro.consistency.set_index(["controller", "dwell_knowledge"]).loc[("U2", False)]
    j_pub = float(pub["J_published"])
    head = ("- **the U2-without-dwell row**: the published script `U2_no_dwell_time.m` "
            "sets X(t + tau) = X(t) (no partial prediction at all); the transcription "
            f"`orchestrator.published` of that script gives J = {j_pub:.2f}, the paper's "
            "printed 781. The paper folder's README says this row \"comes out near 822\"; "
            "that is what one gets by keeping the one-term left-rule sum of (7) there "
            "(821.7, see docs/architecture.md), which is not what the published script does. "
            "So the printed 781 does follow from the published script, and the README's "
            "remark is wrong on this point. ")
    if abs(u2nd - j_pub) <= 5e-3 * j_pub:
        return head + f"The compat FMU pipeline agrees: J = {u2nd:.2f}."
    return head + (f"**The compat FMU pipeline does not reproduce it: J = {u2nd:.2f}** "
                   f"({_pct(u2nd, j_pub)} from the script).")


def _ranking_sentence(t: pd.DataFrame, plan: Plan) -> str:
    comp = {_label(k): _table_J(t, k, "compat", plan.compat_h) for k in TABLE_ROWS}
    ex = {_label(k): _table_J(t, k, "exact", plan.exact_h[-1]) for k in TABLE_ROWS}
    rank_c, rank_e = sorted(comp, key=comp.get), sorted(ex, key=ex.get)
    order = " < ".join(rank_e)
    if rank_c == rank_e:
        return f"The ranking of the controllers is the same in both: {order}."
    return (f"The ranking differs: compat {' < '.join(rank_c)}, exact {order}.")


def _theory_section(repro: Reproduction) -> str:
    th = repro.theory
    keys = [("epsilon", "epsilon (14)", "1.2509"), ("epsilon_bar", "bar epsilon (15)", "2.5018"),
            ("epsilon_star", "eps* (75)", "1.9687e-11"),
            ("epsilon_bar_star", "bar eps*", "1.9687e-11"),
            ("tau_d_star", "tau_d* (76)", "21.002"), ("tau_bar_d_star", "bar tau_d*", "21.002")]
    def fmt(v, key):
        if v is None or not math.isfinite(v):
            return "inf"
        return f"{v:.4f}" if key.startswith("tau") or v > 1e-3 else f"{v:.5g}"

    rows = [[label, fmt(th["published"][k], k), fmt(th["exact"][k], k), paper]
            for k, label, paper in keys]
    pub, ex = th["published"], th["exact"]
    holds = {True: "holds", False: "does not hold"}
    return "\n".join([
        "## 2. Theorems 1 and 2: the constants",
        "",
        "`published` evaluates the constants as the authors' script does (third-order "
        "Taylor polynomial of e^{eps D}, element-wise B_i .* S_i, beta at 0.9 eps* without "
        "the division by lambda_max(S_i)); `exact` uses the paper's formulas "
        "(`controllers.theory`, method=\"exact\"). Both are in `theory.json` with the "
        "full certificates.",
        "",
        _md_table(["quantity", "published", "exact", "paper"], rows),
        "",
        f"- epsilon = {pub['epsilon']:.4f} and bar epsilon = {pub['epsilon_bar']:.4f} exceed "
        f"eps* = {pub['epsilon_star']:.4g} (published; {ex['epsilon_star']:.4g} exact) by "
        f"about eleven orders of magnitude, and tau_d = {pub['tau_d']:g} is far below "
        f"tau_d* = {pub['tau_d_star']:.2f}: Theorem 1 {holds[bool(pub['theorem1_holds'])]} "
        f"and Theorem 2 {holds[bool(pub['theorem2_holds'])]} for this example (exact: "
        f"{holds[bool(ex['theorem1_holds'])]}, {holds[bool(ex['theorem2_holds'])]}). The "
        "simulations nevertheless converge, which is the paper's point that the bounds are "
        "conservative; the example is not covered by the theorems.",
    ])


def _margin_text(repro: Reproduction, c: str, hist: str, side: int) -> str:
    """``"0.4 %"``; ``">= 20.0 %"`` when no instability was found within the cap;
    ``"8.5 % (fails at 8.7 %)"`` when the final bracket is wider than one step."""
    search = repro.searches[(c, hist, side)]
    row = repro.margins[(repro.margins["controller"] == c) & (repro.margins["history"] == hist)]
    value = float(row["margin_low" if side < 0 else "margin_high"].iloc[0])
    if not math.isfinite(value):
        return "n/a"
    if search.censored:
        return f">= {100 * value:.1f} %"
    if search.unstable_at - search.stable_at > 1:
        top = 100 * search.unstable_at / search.nominal
        return f"{100 * value:.1f} % (fails at {top:.1f} %)"
    return f"{100 * value:.1f} %"


def _bracket_ratios(repro: Reproduction, c: str, hist: str, side: int):
    """Decay ratios at the last passing and the first failing delay of a search."""
    search, plan, N_c = repro.searches[(c, hist, side)], repro.plan, repro.N_c

    def ratio(distance):
        if distance is None:
            return None
        spec = mismatch_spec(plan, c, hist, search.point(distance), N_c)
        out = repro.outcomes.get(replace(spec, keep=False))
        return None if out is None else out.decay

    return ratio(search.stable_at), ratio(search.unstable_at)


def _bracket_text(repro: Reproduction, c: str, hist: str, side: int) -> str:
    ok, bad = _bracket_ratios(repro, c, hist, side)
    if ok is None:
        return "n/a"
    return f"{ok:.3g} -> " + ("none failed" if bad is None else f"{bad:.3g}")


def _threshold_note(repro: Reproduction) -> str:
    """Which margins the threshold decides (first failing point still decaying)."""
    soft, sharp = [], []
    for c in MISMATCH_CONTROLLERS:
        for hist in HISTORIES:
            for side, word in ((-1, "low"), (1, "high")):
                ok, bad = _bracket_ratios(repro, c, hist, side)
                if bad is None or ok is None:
                    continue
                (soft if bad < 1.0 else sharp).append(f"{c}/{hist}/{word}")
    text = ("**What decides each margin.** Where the first failing delay has a decay ratio "
            "above 1 the state grows there: the margin is a change from decay to growth, "
            "and the threshold's exact value hardly matters")
    text += f" ({', '.join(sharp)})." if sharp else " (none here)."
    if soft:
        text += (" Where it is still below 1 the state still decays there, only slower than "
                 f"the criterion demands, so the margin is a decay-rate margin and a weaker "
                 f"threshold would widen it ({', '.join(soft)}).")
    return text


def _jump_note(repro: Reproduction) -> str:
    """How sharply the decay ratio jumps across the unchecked brackets."""
    jumps = []
    for c in MISMATCH_CONTROLLERS:
        for hist in HISTORIES:
            if hist in repro.plan.check_histories:
                continue
            for side in (-1, 1):
                ok, bad = _bracket_ratios(repro, c, hist, side)
                if ok and bad is not None:
                    jumps.append(bad / ok)
    if not jumps:
        return ""
    return (f" The other brackets are not re-run: across them the decay ratio jumps by a "
            f"factor {min(jumps):.1f} or more within one bracket (table above).")


def _horizon_text(repro: Reproduction) -> list[str]:
    """The horizon check: verdicts at T and at check_T for every bracket end."""
    chk, plan = repro.check, repro.plan
    if chk is None or not len(chk):
        return ["", "**Horizon check.** Not run in this plan (the `--fast` horizon is short, "
                "so its verdicts near a margin are indicative only)."]
    T, Tc = plan.mismatch_T, plan.check_T

    def cell(ratio, ok):
        return f"{ratio:.3g} ({'stable' if ok else 'fails'})"

    rows = [[r.controller, r.history, r.side, f"{r.ratio:.3f}", cell(r.decay_T, r.stable_T),
             cell(r.decay_check, r.stable_check)] for r in chk.itertuples()]
    agree = chk["stable_T"] == chk["stable_check"]
    text = [
        "",
        f"**Horizon check.** Both ends of the final brackets of the "
        f"{'/'.join(plan.check_histories)} searches were run again with "
        f"T = {Tc:g} s (windows [{Tc / 4:g}, {Tc / 2:g}] and [{0.75 * Tc:g}, {Tc:g}]); "
        f"{int(agree.sum())} of {len(chk)} verdicts are the same." + _jump_note(repro),
        "",
        _md_table(["controller", "history", "side", "D/D_c", f"decay ratio, T = {T:g} s",
                   f"decay ratio, T = {Tc:g} s"], rows),
    ]
    if not agree.all():
        bad = chk[~agree]
        which = ", ".join(f"{r.controller}/{r.history}/{r.side} at {r.ratio:.3f}"
                          for r in bad.itertuples())
        text += ["", f"Where the verdicts differ ({which}) the loop is close to neutral: "
                 "over tens of seconds the growth of the switched loop depends on the mode "
                 "sequence inside the windows, so a longer horizon can turn a slow decay into "
                 "a slow growth or back. Those margins are known only to within the spread "
                 "of such points; the others are not affected."]
    return text


def _mismatch_grid_table(repro: Reproduction) -> str:
    m = repro.mismatch
    plan, N_c = repro.plan, repro.N_c
    grid = [n / N_c for n in grid_steps(plan, N_c)]
    rows = []
    for c in MISMATCH_CONTROLLERS:
        for hist in HISTORIES:
            sub = m[(m["controller"] == c) & (m["history"] == hist)]
            cells = []
            for r in grid:
                hit = sub[np.isclose(sub["ratio"], r)]
                if not len(hit):
                    cells.append("")
                    continue
                J, ok = float(hit["J"].iloc[0]), bool(hit["stable"].iloc[0])
                cells.append(f"{_j(J)}{'' if ok else ' (unstable)'}")
            rows.append([c, hist] + cells)
    return _md_table(["controller", "history"] + [f"D/D_c={r:g}" for r in grid], rows)


def _mismatch_findings(repro: Reproduction) -> list[str]:
    mg = repro.margins.set_index(["controller", "history"])
    lines = []
    for c in MISMATCH_CONTROLLERS:
        own, pub = mg.loc[(c, "own")], mg.loc[(c, "published")]
        lines.append(
            f"- **{c}**: implementable (`own`) low {_margin_text(repro, c, 'own', -1)}, "
            f"high {_margin_text(repro, c, 'own', 1)}; published alignment "
            f"low {_margin_text(repro, c, 'published', -1)}, "
            f"high {_margin_text(repro, c, 'published', 1)}"
            + _compare(own, pub) + ".")
    return lines


def _compare(own, pub) -> str:
    ratios = []
    for side in ("margin_low", "margin_high"):
        a, b = float(own[side]), float(pub[side])
        if math.isfinite(a) and math.isfinite(b) and a > 0:
            ratios.append(b / a)
    if not ratios:
        return ""
    span = f"{min(ratios):.0f}" if round(min(ratios)) == round(max(ratios)) else \
        f"{min(ratios):.0f} to {max(ratios):.0f}"
    return (f"; the published alignment's margins are {span} times the implementable ones "
            "(lower bounds where marked >=)")


def _estimate_check(repro: Reproduction) -> str:
    """Compare the implementable margins with the estimate 1 / |K e^{A D_c} B|."""
    g = repro.loop_gains
    mg = repro.margins.set_index(["controller", "history"])
    est = {"U1": 1 / g["U1"], "U2": 1 / g["U2"], "exact": 1 / float(np.mean(g["exact"]))}
    ratios = [float(mg.loc[(c, "own"), side]) / est[c] for c in est
              for side in ("margin_low", "margin_high")]
    if all(0.5 <= r <= 2.0 for r in ratios):
        return ("The implementable margins found by bisection agree with this estimate "
                f"within a factor {max(max(ratios), 1 / min(ratios)):.2f}: the cause is the "
                "strongly unstable open loop (e^{A D_c} is large) with a long delay, not the "
                "averaging, and the exact predictor shares it.")
    return ("The implementable margins found by bisection differ from this estimate by "
            f"factors {min(ratios):.2f} .. {max(ratios):.2f}, so it explains their order "
            "of magnitude only.")


def _finding(repro: Reproduction) -> str:
    """The headline of the mismatch study, from the margins of this run."""
    mg = repro.margins.set_index(["controller", "history"])
    own = [float(mg.loc[(c, "own"), side]) for c in ("U1", "U2")
           for side in ("margin_low", "margin_high")]
    pub = {side: [float(mg.loc[(c, "published"), side]) for c in ("U1", "U2")]
           for side in ("margin_low", "margin_high")}
    censored = {side: [repro.searches[(c, "published", d)].censored for c in ("U1", "U2")]
                for side, d in (("margin_low", -1), ("margin_high", 1))}

    def span(side):
        lo, hi = min(pub[side]), max(pub[side])
        text = f"{100 * lo:.1f} %" if abs(hi - lo) < 1e-12 else \
            f"{100 * lo:.1f} .. {100 * hi:.1f} %"
        return (">= " if all(censored[side]) else "") + text

    lead = ("The paper's \"about +-7 %\" (U1 and U2) is not what an implementable "
            "controller achieves here." if max(own) < 0.07 else
            "An implementable controller keeps at least the paper's \"about +-7 %\" here.")
    return ("**Finding.** " + lead + " With the published alignment, which "
            f"needs the true delay, U1 and U2 tolerate true delays shorter by {span('margin_low')} "
            f"and longer by {span('margin_high')} (stability criterion above; on the "
            "short-delay side J over [0, 10] grows steeply, see the table below). With "
            "their own history, the only implementable choice, they tolerate "
            + (f"{100 * min(own):.1f} %" if abs(max(own) - min(own)) < 5e-4 else
               f"{100 * min(own):.1f} .. {100 * max(own):.1f} %") + " either way"
            + (" (to this plan's coarse resolution: the first failing delays are in the "
               "margin table)" if _coarse(repro, "own") else "") + "."
            + _five_percent(repro))


def _coarse(repro: Reproduction, hist: str) -> bool:
    return any(s.unstable_at is not None and s.unstable_at - s.stable_at > 1
               for (c, h, _), s in repro.searches.items() if h == hist and c != "exact")


def _five_percent(repro: Reproduction) -> str:
    """J at -5 % and +5 % with the published alignment against nominal (the paper's Fig 10)."""
    m = repro.mismatch
    parts = []
    for c in ("U1", "U2"):
        sub = m[(m["controller"] == c) & (m["history"] == "published")]
        nom = sub[np.isclose(sub["ratio"], 1.0)]["J"]
        lo = sub[np.isclose(sub["ratio"], 0.95)]["J"]
        hi = sub[np.isclose(sub["ratio"], 1.05)]["J"]
        if len(nom) and len(lo) and len(hi):
            n = float(nom.iloc[0])
            parts.append(f"{c} J = {float(lo.iloc[0]):.0f} at -5 % and "
                         f"{float(hi.iloc[0]):.0f} at +5 % against {n:.0f} nominal "
                         f"({float(lo.iloc[0]) / n:.0f} and {float(hi.iloc[0]) / n:.1f} times)")
    if not parts:
        return ""
    sel = m[(m["history"] == "published") & m["controller"].isin(["U1", "U2"])
            & (np.isclose(m["ratio"], 0.95) | np.isclose(m["ratio"], 1.05))]
    verdict = ("the loop stays stable, as the paper says" if sel["stable"].all() else
               "the loop does not pass the stability criterion at every one of these points")
    return (f" At the paper's +-5 % (Fig. 10), with the published alignment {verdict}; "
            "the cost is: " + "; ".join(parts) + ".")


def loop_gains(scenario) -> dict:
    """|K e^{A D_c} B| per controller: the gain of the mismatch term of the prediction.

    U1: K_bar e^{A_bar D_c} B_bar; U2: (1/p) sum_i K_i e^{A_i D_c} B_i; exact: the range of
    K_i e^{A_i D_c} B_i over the modes (its gain and prediction follow the true modes);
    ``max_eig``: the largest real part of an eigenvalue of the A_i.
    """
    from scipy.linalg import expm

    A, B, K = scenario.plant.A, scenario.plant.B, scenario.gains()
    A_bar, B_bar, K_bar = scenario.averages(K)
    D = scenario.controller_delay
    per_mode = [K[i] @ expm(A[i] * D) @ B[i] for i in range(len(A))]
    return {"U1": float(np.linalg.norm(K_bar @ expm(A_bar * D) @ B_bar, 2)),
            "U2": float(np.linalg.norm(sum(per_mode) / len(per_mode), 2)),
            "exact": tuple(float(np.linalg.norm(g, 2)) for g in per_mode),
            "max_eig": float(max(np.linalg.eigvals(a).real.max() for a in A))}


def _mechanism(repro: Reproduction) -> list[str]:
    g = repro.loop_gains
    if not g:
        return []
    ex = g["exact"]
    return [
        "",
        "**Why the implementable margin is so small.** With its own history the "
        "controller's input sum assumes that the controls of [t - D_c, t] act on the plant "
        "during [t, t + D_c]; with a true delay D the ones that do are those of "
        "[t - D, t - D + D_c]. Integrating the difference by parts, its largest part is "
        "-(D - D_c) e^{A D_c} B u(t - D_c), so the control acquires a self-loop "
        "u(t) ~ -(D - D_c) K e^{A D_c} B u(t - D_c) + ...: a delayed loop with gain "
        "|D - D_c| |K e^{A D_c} B|, which cannot be stable once that gain exceeds 1. Here "
        f"|K_bar e^{{A_bar D_c}} B_bar| = {g['U1']:.1f} (U1), "
        f"|(1/p) sum_i K_i e^{{A_i D_c}} B_i| = {g['U2']:.1f} (U2) and "
        f"|K_i e^{{A_i D_c}} B_i| = {min(ex):.1f} .. {max(ex):.1f} over the modes (exact "
        f"predictor), i.e. a mismatch of about 1/{g['U1']:.0f} = {100 / g['U1']:.2f} % of "
        f"D_c (U1), {100 / g['U2']:.2f} % (U2), {100 / max(ex):.2f} .. {100 / min(ex):.2f} % "
        "(exact). " + _estimate_check(repro) + " The published alignment reads exactly "
        "the controls that act on [t, t + D_c], so this term does not appear; what is left "
        "is a timing error of the horizon, which the loop tolerates far better (for "
        "shorter true delays J grows steeply instead, e.g. the J column at D/D_c = 0.95 "
        "below).",
        "",
        _finding(repro),
    ]


def _mismatch_section(repro: Reproduction) -> str:
    plan, N_c = repro.plan, repro.N_c
    sig = repro.out / "mismatch_signal.csv"
    n_sw = max(0, sum(1 for _ in sig.open()) - 2) if sig.is_file() else 0
    tol = max(1, int(round(plan.bisection_tol * N_c)))
    rel = (f" or {100 * plan.bisection_rel:g} % of the margin, whichever is larger"
           if plan.bisection_rel else "")
    T = plan.mismatch_T
    return "\n".join([
        "## 3. Delay mismatch",
        "",
        f"The controllers assume D_c = {N_c * plan.mismatch_h:g} (N_c = {N_c} steps of h = "
        f"{plan.mismatch_h:g}); the plant's true delay is D = n h. U1 and U2 (with dwell "
        "knowledge) and the exact predictor run in the exact discretisation with two "
        "alignments of the stored controls:",
        "",
        "- `history=\"own\"`: the sums use the controller's own outputs over [t - D_c, t] "
        "(implementable: the controller does not know D);",
        "- `history=\"published\"`: the alignment of the published robustness scripts: the "
        "sums read the controls that reach the plant during [t, t + D_c], i.e. the ones "
        "computed during [t - D, t - D + D_c]. It needs the true delay, so it is a "
        "reproduction device, not an implementable controller.",
        "",
        f"**Horizon and signal.** Each run lasts T = {T:g} s. The paper's signal ends at "
        "t = 14.173 with mode 1 for ever, which would turn the last part of the run into a "
        "single-mode test; instead, after 14.173 it is continued by a random dwell-"
        f"admissible signal (dwell times uniform on [0.9, 3] s in whole steps, each new mode "
        f"uniform among the other two, seed {plan.seed}; {n_sw} switches in total, written "
        "to `mismatch_signal.csv`). On [0, 10] it is the paper's signal, so the J in "
        "`mismatch.csv` (always J over [0, 10], comparable with Table 1) is the paper's "
        "experiment.",
        "",
        f"**Stability criterion.** A run is stable when max |x(t)| over [{0.75 * T:g}, {T:g}] "
        f"is below {STABLE_RATIO:g} times max |x(t)| over [{0.25 * T:g}, {0.5 * T:g}] (and the "
        "FMU's divergence guard |x| <= 1e10 never fired). Why it is sound: the closed loop "
        "is linear, so once the response to the initial condition has passed, |x(t)| "
        "behaves like c e^{lambda t} with lambda the growth rate of the switched delay "
        f"system; the ratio is then about e^{{lambda T/2}}. The first quarter of the "
        "horizon is skipped, so transients do not decide; the windows are maxima over "
        f"{T / 4:g} s (several switches and many periods of the loop's oscillations), so "
        "a phase of an oscillation or a single switch does not decide either. Requiring a "
        f"factor {STABLE_RATIO:g} over {T / 2:g} s asks for a decay rate of at least "
        f"ln 2 / {T / 2:g} = {math.log(2) / (T / 2):.3f} 1/s: sustained or slowly "
        "growing oscillations count as unstable (the paper's \"instability or very poor "
        "performance\"). The `decay_ratio` column of `mismatch.csv` is the measured ratio; "
        "the table below gives it at both ends of each final bracket, and the paragraph "
        "after it says which margins the threshold decides.",
        "",
        f"**Margins** (bisection on whole steps, from the nominal delay outwards; resolution "
        f"{tol} step(s) = {100 * tol / N_c:.1f} % of D_c{rel}; a margin is the largest "
        "relative shortfall or excess for which the loop passes the criterion with every "
        "point closer to nominal passing too; \">=\" means no instability was found up "
        f"to {100 * plan.margin_cap:.0f} %):",
        "",
        _md_table(["controller", "history", "margin_low", "margin_high",
                   "decay ratio at bracket (low side)", "decay ratio at bracket (high side)"],
                  [[c, hist, _margin_text(repro, c, hist, -1), _margin_text(repro, c, hist, 1),
                    _bracket_text(repro, c, hist, -1), _bracket_text(repro, c, hist, 1)]
                   for c in MISMATCH_CONTROLLERS for hist in HISTORIES]),
        "",
        _threshold_note(repro),
        *_horizon_text(repro),
        "",
        *_mismatch_findings(repro),
        "- The paper reports that the largest delay perturbation before \"instability or "
        "very poor performance\" is about +-7 % (for U1 and U2, obtained with its published "
        "alignment).",
        *_mechanism(repro),
        "",
        "J over [0, 10] at the grid points:",
        "",
        _mismatch_grid_table(repro),
    ])


def _figures_section(repro: Reproduction) -> str:
    captions = {
        "fig3_tau": "tau(t), the part of the prediction horizon on which the mode is known "
                    "(Fig. 3), exact U1 run",
        "fig4_sigma": "the switching signal sigma(t) of the paper (Fig. 4)",
        "fig5_U1": "X and U under U1 (Fig. 5)", "fig6_U2": "X and U under U2 (Fig. 6)",
        "fig7_U1_no_dwell": "U1 without dwell knowledge (Fig. 7)",
        "fig8_U2_no_dwell": "U2 without dwell knowledge (Fig. 8)",
        "fig9_exact": "the exact predictor (Fig. 9)",
        "comparison": "all controllers: |X| on a log scale, U, and J (paper, compat, exact)",
        "convergence": "J against h relative to the finest exact value, with the compat value",
        "mismatch_responses_own": "+-5 % delay mismatch, implementable history",
        "mismatch_responses_published": "+-5 % delay mismatch, published alignment "
                                        "(the paper's Fig. 10)",
        "mismatch_norms": "|X(t)| over the whole mismatch horizon, both alignments",
        "mismatch_cost": "J against D/D_c with the stability verdicts and the margins",
    }
    lines = ["## 4. Figures", "",
             f"Figs 5-9 and the comparison use the exact discretisation at h = "
             f"{repro.plan.exact_h[0]:g}; every figure is also written as SVG.", ""]
    for name in repro.figures:
        lines += [f"**{name}** - {captions.get(name, name)}", "",
                  f"![{name}](figures/{name}.png)", ""]
    return "\n".join(lines)


def write_report(repro: Reproduction) -> Path:
    """Write ``report.md`` from a finished :class:`Reproduction`."""
    tm = repro.timings
    fast = repro.plan.name == "fast"
    head = [
        "# Reproduction of Section 4 (Katsanikakis and Bekiaris-Liberis)",
        "",
        f"Written by `swdelay reproduce{' --fast' if fast else ''}` on the shipped `paper` "
        f"scenario in {tm.get('total', math.nan):.0f} s "
        f"(simulations {tm.get('simulations', math.nan):.0f} s, of which bisections "
        f"{tm.get('bisection', math.nan):.0f} s; {len(repro.outcomes)} closed-loop runs "
        f"through the plant FMU on {repro.plan.workers} worker processes)."
        + (" This is the `--fast` plan: fewer steps h, mismatch points and a coarse "
           "bisection; run without `--fast` for the full study." if fast else ""),
        "",
        "Files: `table1.csv`, `theory.json`, `mismatch.csv`, `mismatch_margin.csv`, "
        "`mismatch_signal.csv`, `figures/*.png|svg`, this report.",
    ]
    parts = ["\n".join(head), _table1_section(repro), _theory_section(repro),
             _mismatch_section(repro), _figures_section(repro)]
    path = repro.out / "report.md"
    path.write_text("\n\n".join(parts) + "\n")
    return path


def summary_lines(repro: Reproduction) -> list[str]:
    """What the command prints: Table 1, the check, theory headline, margins, files."""
    plan, t = repro.plan, repro.table
    fine = plan.exact_h[-1]
    lines = [f"Table 1 (J):  paper | compat h={plan.compat_h:g} | exact h={fine:g}"]
    for key in TABLE_ROWS:
        lines.append(f"  {_label(key):<12} {PAPER_J[key]:6.0f} | "
                     f"{_table_J(t, key, 'compat', plan.compat_h):9.2f} | "
                     f"{_table_J(t, key, 'exact', fine):9.2f}")
    lines.append(f"compat FMU vs published algorithm: max rel. diff in J "
                 f"{repro.consistency['rel_diff'].max():.1e}")
    pub = repro.theory["published"]
    lines.append(f"theory (published): epsilon={pub['epsilon']:.4f} "
                 f"eps*={pub['epsilon_star']:.4e} tau_d*={pub['tau_d_star']:.2f}")
    lines.append("delay-mismatch margins (low / high):")
    for c in MISMATCH_CONTROLLERS:
        cells = [f"{hist}: {_margin_text(repro, c, hist, -1)} / "
                 f"{_margin_text(repro, c, hist, 1)}" for hist in HISTORIES]
        lines.append(f"  {c:<6} " + "; ".join(cells))
    lines.append(f"wrote {repro.out}/report.md, table1.csv, theory.json, mismatch.csv, "
                 f"mismatch_margin.csv, figures/ ({len(repro.figures)} figures) in "
                 f"{repro.timings.get('total', math.nan):.0f} s")
    return lines
