"""The plan of the reproduction: what is run, with which steps, horizons and delays.

Nothing here simulates. :class:`Plan` fixes the steps, the mismatch grid, the horizons and
the bisection resolution (:data:`FULL`, :data:`FAST`); :class:`PaperRun` is one closed-loop
run on the shipped ``paper`` scenario (named so as not to shadow
:class:`orchestrator.batch.RunSpec`); the ``*_specs`` functions list the runs of each part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swdelay.constants import HISTORIES

#: The paper's Table 1, keyed by (controller, dwell knowledge).
PAPER_J = {("U1", True): 368.0, ("U1", False): 834.0, ("U2", True): 383.0,
           ("U2", False): 781.0, ("exact", True): 232.0}
#: The rows of Table 1 in the paper's order.
TABLE_ROWS = tuple(PAPER_J)
#: The paper's horizon: J is always the integral over [0, PAPER_T].
PAPER_T = 10.0
TABLE_COLUMNS = ["controller", "dwell_knowledge", "discretization", "h", "J", "paper_J"]
MARGIN_COLUMNS = ["controller", "history", "margin_low", "margin_high"]
MISMATCH_CONTROLLERS = ("U1", "U2", "exact")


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
    margins : bool
        Decide stability verdicts and search the margins. Without it only J over [0, 10]
        is reported at the grid points (a verdict needs a long horizon, see ``mismatch_T``).
    stability : bool
        Run the exact stability analysis of :func:`orchestrator.stability.analyse` with its
        default steps (frozen modes at h = 1e-3, margins at 5e-3, the periodic map at 0.02
        checked at 0.01) and add its section to the report.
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
    margins: bool = True
    stability: bool = True
    workers: int = 2
    name: str = "full"


#: The full reproduction.
FULL = Plan()
#: ``--fast``: two exact steps and J at three mismatch points over the paper's [0, 10]; no
#: stability verdicts or margins. A verdict near a margin needs a long horizon (the full
#: plan's U2 bracket already flips between T = 40 and 70 s); a short one would print margins
#: the full run contradicts, so ``--fast`` prints none and says why.
FAST = Plan(exact_h=(1e-3, 5e-4), ratios=(0.95, 1.0, 1.05), mismatch_T=PAPER_T, check_T=None,
            margins=False, stability=False, name="fast")


@dataclass(frozen=True)
class PaperRun:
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
    published : bool
        Run the NumPy transcription of the published scripts
        (:mod:`orchestrator.published`) instead of the plant FMU: the independent oracle
        of the ``compat`` pipeline (its DataFrame is kept whole, not downsampled).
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
    published: bool = False

    @property
    def label(self) -> str:
        """``"U1"``, ``"U1 no dwell"``, ... as used in figures."""
        return self.controller + ("" if self.dwell else " no dwell")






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
    if T + 2.0 <= t_last:
        return base
    tail = SwitchingSignal.random(int(max(base.modes)), 0.9, 3.0, T + 2.0 - t_last,
                                  rng=seed, grid=h, first_mode=m_last)
    instants = np.concatenate([base.instants, np.round(t_last + tail.instants[1:], 9)])
    modes = np.concatenate([base.modes, tail.modes[1:]])
    return SwitchingSignal(instants, modes)


def scenario_overrides(spec: PaperRun, D_c: float) -> dict:
    """``--set`` overrides of the paper scenario for one run."""
    out = {"controller.type": spec.controller, "controller.use_dwell_time": spec.dwell,
           "controller.discretization": spec.discretization,
           "controller.history": spec.history, "controller.delay": D_c,
           "simulation.h": spec.h,
           "simulation.integrator": "euler" if spec.discretization == "compat" else "exact"}
    if spec.delay_steps is not None:
        out["plant.D"] = round(spec.delay_steps * spec.h, 12)
    return out



def table_specs(plan: Plan) -> list[PaperRun]:
    """The Table 1 runs: compat at ``plan.compat_h`` and exact at every ``plan.exact_h``."""
    specs = []
    for ctrl, dwell in TABLE_ROWS:
        specs.append(PaperRun(ctrl, dwell, "compat", plan.compat_h, keep=True))
        for h in plan.exact_h:
            specs.append(PaperRun(ctrl, dwell, "exact", h, keep=h == plan.exact_h[0]))
    return specs


def published_specs(plan: Plan) -> list[PaperRun]:
    """The oracle of every Table 1 row: the published algorithm at ``plan.compat_h``."""
    return [PaperRun(ctrl, dwell, "compat", plan.compat_h, keep=True, published=True)
            for ctrl, dwell in TABLE_ROWS]


def mismatch_spec(plan: Plan, controller: str, history: str, n: int, N_c: int,
                  keep: bool = False) -> PaperRun:
    """One mismatch run (U1/U2 with dwell knowledge or exact, D = n h, extended signal)."""
    return PaperRun(controller, True, "exact", plan.mismatch_h, plan.mismatch_T,
                   delay_steps=n, history="own" if n == N_c else history, extended=True,
                   keep=keep)


def grid_steps(plan: Plan, N_c: int) -> list[int]:
    """The mismatch grid in whole steps, nominal included."""
    return sorted({int(round(r * N_c)) for r in plan.ratios} | {N_c})


def mismatch_grid_specs(plan: Plan, N_c: int) -> list[PaperRun]:
    """Every grid point for every controller and history; the +-5% runs keep their data."""
    shown = {int(round(0.95 * N_c)), int(round(1.05 * N_c)), N_c}
    return [mismatch_spec(plan, c, hist, n, N_c, keep=n in shown)
            for c in MISMATCH_CONTROLLERS for hist in HISTORIES for n in grid_steps(plan, N_c)]

