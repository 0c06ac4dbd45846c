"""Which figures the reproduction draws, from which runs, with which titles.

The drawing itself is :mod:`orchestrator.figures`; here each figure becomes a job
``(stem, builder name, args)``, drawn by :func:`write_figures` in a few processes of its own
(the figures are not runs: they take no part in :mod:`orchestrator.batch`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from orchestrator.reproduce.plan import (
    MISMATCH_CONTROLLERS,
    PAPER_J,
    PAPER_T,
    TABLE_ROWS,
    PaperRun,
    mismatch_spec,
)
from orchestrator.reproduce.tables import row_label, table_J
from swdelay.constants import HISTORIES

if TYPE_CHECKING:
    from orchestrator.reproduce.driver import Reproduction


#: Stem and title of the paper's Figs 5-9, by Table 1 row.
_FIG_TITLES = {("U1", True): ("fig5_U1", "U1, average predictor (4)-(7)", 5),
               ("U2", True): ("fig6_U2", "U2, averaging of predictors (10)-(12)", 6),
               ("U1", False): ("fig7_U1_no_dwell",
                               r"U1 without dwell knowledge, $\tau(t) = 0$", 7),
               ("U2", False): ("fig8_U2_no_dwell",
                               r"U2 without dwell knowledge, $\tau(t) = 0$", 8),
               ("exact", True): ("fig9_exact", "Exact predictor feedback (18)", 9)}


def paper_figure_title(key: tuple[str, bool], J: float, h: float) -> str:
    """Title of Figs 5-9: they show the published scheme (compat), as the paper's do.

    It names the discretisation and the J shown (trapezoid rule of the scripts) with the
    paper's printed value.
    """
    _, title, number = _FIG_TITLES[key]
    return (f"{title}, as the paper's Fig. {number}\npublished scheme (compat), h = {h:g}: "
            f"J = {J:.2f} (trapezoid rule; paper: {PAPER_J[key]:g})")


#: Every figure stem :func:`figure_jobs` draws, in report order.
FIGURE_STEMS = ("fig3_tau", "fig4_sigma", *(name for name, _, _ in _FIG_TITLES.values()),
                "comparison", "convergence", *(f"mismatch_responses_{h}" for h in HISTORIES),
                "mismatch_norms", "mismatch_cost")


def figure_jobs(repro: Reproduction) -> list[tuple[str, str, tuple]]:
    """Every figure as ``(stem, builder in orchestrator.figures, args)``, in report order."""
    plan = repro.plan
    runs = {key: repro.outcome(PaperRun(key[0], key[1], "exact", plan.exact_h[0])).df
            for key in TABLE_ROWS}
    compat = {key: repro.outcome(PaperRun(key[0], key[1], "compat", plan.compat_h)).df
              for key in TABLE_ROWS}
    u1 = runs[("U1", True)]
    jobs = [("fig3_tau", "tau_figure", (u1, 0.9)), ("fig4_sigma", "sigma_figure", (u1,))]
    for key, (name, _, _) in _FIG_TITLES.items():
        J = table_J(repro.table, key, "compat", plan.compat_h)
        jobs.append((name, "response_figure",
                     (compat[key], paper_figure_title(key, J, plan.compat_h))))
    jobs.append(("comparison", "comparison_figure",
                 ({row_label(k): runs[k] for k in TABLE_ROWS}, _cost_series(repro),
                  f"All controllers on the paper's example: |X| and U in the exact "
                  f"discretisation, h = {plan.exact_h[0]:g}; J of every pipeline")))
    jobs.append(("convergence", "convergence_figure", (repro.table,)))
    return jobs + _mismatch_figure_jobs(repro)


def draw_figure(folder: str, name: str, builder: str, args: tuple) -> str:
    """Build one figure with ``orchestrator.figures.<builder>(*args)`` and save it."""
    from orchestrator import figures

    figures.save_figure(getattr(figures, builder)(*args), folder, name)
    return name


def write_figures(repro: Reproduction, workers: int = 0, folder=None) -> list[str]:
    """Write every figure (PNG and SVG) into ``folder`` (default ``out/figures``); return the
    stems in order.

    With ``workers`` > 0 the figures are drawn by that many processes (Matplotlib holds the
    GIL: one figure of the mismatch study takes as long as all the others), in this process
    otherwise. On any exception, Ctrl-C included, the drawing processes are stopped at once.
    """
    folder = str(repro.out / "figures" if folder is None else folder)
    jobs = figure_jobs(repro)
    if workers <= 0:
        return [draw_figure(folder, *job) for job in jobs]
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(min(workers, len(jobs)), initializer=_drawing_process)
    try:
        futures = [pool.submit(draw_figure, folder, *job) for job in jobs]
        stems = [f.result() for f in futures]
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown()
    return stems


def _drawing_process() -> None:
    """Ctrl-C is the parent's to handle: it stops the drawing processes."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop(pool) -> None:
    """Cancel what is queued and terminate the pool's processes at once."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        proc.terminate()



def _cost_series(repro: Reproduction) -> dict:
    plan = repro.plan
    fine = plan.exact_h[-1]
    return {"paper (Table 1)": {row_label(k): PAPER_J[k] for k in TABLE_ROWS},
            f"compat, h = {plan.compat_h:g}": {row_label(k): table_J(repro.table, k, "compat",
                                                                   plan.compat_h)
                                               for k in TABLE_ROWS},
            f"exact, h = {fine:g}": {row_label(k): table_J(repro.table, k, "exact", fine)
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
        title = (f'Delay mismatch +-5 %, history="{hist}", exact discretisation'
                 + (" (the paper's Fig. 10 alignment)" if hist == "published" else
                    ", |X_i(t)| on a log axis"))
        jobs.append((f"mismatch_responses_{hist}", "mismatch_response_figure",
                     (runs, title, None, hist == "own")))
    jobs.append(("mismatch_norms", "mismatch_norm_figure",
                 (norms, f"|X(t)| over the mismatch horizon T = {plan.mismatch_T:g} s")))
    jobs.append(("mismatch_cost", "mismatch_cost_figure", (repro.mismatch,
                                                           margins_with_bounds(repro))))
    return jobs


def margins_with_bounds(repro: Reproduction):
    """The margin table with ``censored_low`` / ``censored_high`` (lower bounds), or None."""
    if repro.margins is None:
        return None
    out = repro.margins.copy()
    for side, d in (("low", -1), ("high", 1)):
        out[f"censored_{side}"] = [repro.searches[(c, h, d)].censored
                                   for c, h in zip(out["controller"], out["history"])]
    return out

