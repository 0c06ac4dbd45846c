"""The whole stability analysis of a scenario: frozen modes, periodic map, minimum dwell.

:func:`analyse` returns the content of ``stability.json``::

    {"h": H, "frozen": [{"controller", "mode" (1-based), "history", "rho", "rate",
                         "margin_low", "margin_high"}, ...],
     "periodic": {...}, "min_dwell": {"U1": ..., "U2": ..., "exact": ...},
     "theorem": {...}, "settings": {...}, "timing": {...}}

Margins are in percent of D_c (None when the frozen mode is unstable at D = D_c; equal to
``settings.margin_cap`` when no instability was found up to it). ``min_dwell[c]`` is the
smallest grid tau_d such that every periodic signal of the family with dwells in
[tau_d', bar tau_d] is stable for every grid tau_d' in [tau_d, bar tau_d] (bar tau_d the
scenario's); see :func:`min_dwell` for what it proves.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from orchestrator.stability.build import LAWS, scenario_law, scenario_matrices
from orchestrator.stability.frozen import delay_margins, frozen_mode
from orchestrator.stability.lifted import LiftedPlant
from orchestrator.stability.periodic import (
    DwellMap,
    IntervalTransfers,
    cyclic_words,
    dwell_map,
    exact_interval,
    monodromy_rate,
)
from swdelay.errors import ConfigurationError

__all__ = ["Settings", "DEFAULT_GRID", "analyse", "frozen_analysis", "periodic_analysis",
           "min_dwell"]

#: Dwell grid (s) of the map: both axes; multiples of 0.1 so that h = 0.02, 0.01, 1e-3 fit.
DEFAULT_GRID = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0,
                8.0, 10.0, 13.0, 16.0, 20.0)


@dataclass(frozen=True)
class Settings:
    """What the analysis computes and at which steps.

    h : step of the frozen-mode rho and rate; margin_h : step of the delay-margin
    bisection (each point is an eigenvalue problem of size D/margin_h); map_h, fine_h :
    steps of the periodic map and of its convergence check; grid : dwell grid (s);
    margin_cap, margin_tol : the delay scan (fractions of D_c); margins : compute the
    delay margins at all; laws, histories : what to analyse; crosscheck : run the FMU
    co-simulation checks of :func:`crosschecks`.
    """

    h: float = 1e-3
    margin_h: float = 5e-3
    map_h: float = 0.02
    fine_h: float = 0.01
    grid: tuple = DEFAULT_GRID
    margin_cap: float = 0.2
    margin_tol: float = 1e-3
    margins: bool = True
    laws: tuple = LAWS
    histories: tuple = ("own", "published")
    crosscheck: bool = True

    def check(self, scenario) -> None:
        """Raise ConfigurationError naming every step or grid value that does not fit."""
        problems = []
        D = scenario.controller_delay
        for name in ("h", "margin_h", "map_h", "fine_h"):
            h = getattr(self, name)
            if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
                problems.append(f"{name} = {h!r}: expected a positive number")
                continue
            if abs(D / h - round(D / h)) > 1e-6 * D / h:
                problems.append(f"{name} = {h!r}: D_c = {D:g} is not a multiple of it")
            td = scenario.signal_config.tau_d
            if td is not None and abs(td / h - round(td / h)) > 1e-6 * td / h:
                problems.append(f"{name} = {h!r}: tau_d = {td:g} is not a multiple of it")
        for name in ("map_h", "fine_h"):
            h = getattr(self, name)
            if isinstance(h, (int, float)) and h > 0:
                off = [g for g in self.grid if abs(g / h - round(g / h)) > 1e-6 * g / h]
                if off:
                    problems.append(f"{name} = {h!r}: dwell grid values {off} are not "
                                    "multiples of it")
        if problems:
            raise ConfigurationError(problems)


def frozen_analysis(scenario, s: Settings, progress=None) -> list[dict]:
    """One record per (controller, mode, history): rho, rate, margins (percent of D_c)."""
    mats = scenario_matrices(scenario)
    A, B, D_c = mats["A"], mats["B"], mats["D_c"]
    plant = LiftedPlant.from_modes(A, B, D_c, s.h)
    out = []
    for kind in s.laws:
        law = scenario_law(scenario, kind, s.h, mats=mats)
        coarse = law if s.margin_h == s.h else scenario_law(scenario, kind, s.margin_h,
                                                            mats=mats)
        for mode in range(A.shape[0]):
            fm = frozen_mode(law, plant, mode)     # at D = D_c both alignments coincide
            for history in s.histories:
                lo = hi = None
                if s.margins:
                    lo, hi = delay_margins(coarse, A, B, mode, history, cap=s.margin_cap,
                                           tol=s.margin_tol)
                out.append({"controller": kind, "mode": mode + 1, "history": history,
                            "rho": fm.rho, "rate": fm.rate, "margin_low": lo,
                            "margin_high": hi})
                if progress:
                    progress(f"frozen {kind} mode {mode + 1} {history}")
    return out


def _maps(scenario, h, grid, laws, mats):
    plant = LiftedPlant.from_modes(mats["A"], mats["B"], mats["D_c"], h)
    big = max(max(grid), mats["D_c"])
    out = {}
    for kind in laws:
        if kind == "exact":
            out[kind] = dwell_map(kind, None, plant, grid, K=mats["K"])
        else:
            law = scenario_law(scenario, kind, h, tau_d=big, mats=mats)
            out[kind] = dwell_map(kind, law, plant, grid)
    return out


def _signal_rate(kind, scenario, h, grid, signal, tau_d, mats, cache):
    """Rate of one periodic signal at step h (for the convergence check)."""
    plant = LiftedPlant.from_modes(mats["A"], mats["B"], mats["D_c"], h)
    modes = [m - 1 for m in signal["modes"]]
    steps = [int(round(d / h)) for d in signal["dwells"]]
    if kind == "exact":
        blocks = [exact_interval(plant, mats["K"], s, n) for s, n in zip(modes, steps)]
    else:
        if kind not in cache:
            big = max(max(grid), mats["D_c"])
            law = scenario_law(scenario, kind, h, tau_d=big, mats=mats)
            cache[kind] = IntervalTransfers(law, plant, [int(round(g / h)) for g in grid])
        n_d = int(round(tau_d / h))
        blocks = [cache[kind].transfer(s, n, n_d) for s, n in zip(modes, steps)]
    return monodromy_rate(blocks, sum(signal["dwells"]))


def min_dwell(dmap, bar_tau_d: float) -> dict:
    """Minimum dwell time read off a map for the upper bound ``bar_tau_d`` (on the grid).

    Returns ``value`` (the smallest grid tau_d from which on every grid tau_d <= bar_tau_d
    has all its periodic signals stable; None if even bar_tau_d fails), ``censored`` (True
    when that is the smallest grid value: the truth may be lower), ``unstable_below`` (the
    largest grid tau_d with a destabilising periodic signal: a proof that the true minimum
    dwell time for this bar tau_d exceeds it) and that signal.
    """
    g = list(dmap.grid)
    j = int(np.argmin(np.abs(np.array(g) - bar_tau_d)))
    stable = [bool(dmap.rho[i, j] < 1.0) for i in range(j + 1)]
    value, i0 = None, None
    for i in range(j, -1, -1):
        if not stable[i]:
            break
        value, i0 = g[i], i
    bad = [i for i in range(j + 1) if not stable[i]]
    ub = bad[-1] if bad else None
    return {"bar_tau_d": g[j], "value": value, "censored": i0 == 0,
            "unstable_below": None if ub is None else g[ub],
            "destabilising_signal": None if ub is None else dmap.signal[ub][j],
            "destabilising_rho": None if ub is None else float(dmap.rho[ub, j])}


def _largest_bar(dmap, tau_d):
    g = list(dmap.grid)
    i = int(np.argmin(np.abs(np.array(g) - tau_d)))
    best = None
    for j in range(i, len(g)):
        if dmap.rho[i, j] < 1.0:
            best = g[j]
        else:
            return {"tau_d": g[i], "value": best, "censored": False,
                    "destabilising_signal": dmap.signal[i][j],
                    "destabilising_rho": float(dmap.rho[i, j])}
    return {"tau_d": g[i], "value": best, "censored": True, "destabilising_signal": None,
            "destabilising_rho": None}


def _nan_to_none(a):
    return [[None if not np.isfinite(v) else float(v) for v in row] for row in a]


def periodic_analysis(scenario, s: Settings, progress=None) -> tuple[dict, dict, dict]:
    """The maps at map_h, their check at fine_h, the paper box, bar tau_d and min dwell.

    Returns (periodic section, min_dwell section, the DwellMap objects for the figures).
    """
    mats = scenario_matrices(scenario)
    grid = [float(g) for g in s.grid]
    sc = scenario.signal_config
    tau_d = sc.tau_d if sc.tau_d is not None else grid[0]
    bar = sc.tau_bar_d if sc.tau_bar_d is not None else grid[-1]
    t0 = time.perf_counter()
    maps = _maps(scenario, s.map_h, grid, s.laws, mats)
    t_map = time.perf_counter() - t0
    if progress:
        progress("periodic map")
    section = {"h": s.map_h, "h_fine": s.fine_h, "grid": grid,
               "words": [[m + 1 for m in w] for w in cyclic_words(mats["A"].shape[0])],
               "family": "length-2 words: every dwell pair from the grid within [tau_d, "
                         "bar tau_d]; length-3 and length-4 words: dwells in {tau_d, "
                         "bar tau_d}; U1/U2 use the cell's tau_d in (5)-(6)",
               "maps": {}, "paper_box": {}, "largest_bar_tau_d": {}, "convergence": {},
               "min_dwell": {}}
    t0 = time.perf_counter()
    cache = {}
    mins = {}
    ib = int(np.argmin(np.abs(np.array(grid) - tau_d)))
    jb = int(np.argmin(np.abs(np.array(grid) - bar)))
    for kind, dm in maps.items():
        section["maps"][kind] = {"rate": _nan_to_none(dm.rate), "rho": _nan_to_none(dm.rho),
                                 "worst_signal": dm.signal, "evaluated": dm.evaluated}
        section["paper_box"][kind] = {"tau_d": grid[ib], "bar_tau_d": grid[jb],
                                      "rho": float(dm.rho[ib, jb]),
                                      "rate": float(dm.rate[ib, jb]),
                                      "signal": dm.signal[ib][jb]}
        section["largest_bar_tau_d"][kind] = _largest_bar(dm, tau_d)
        md = min_dwell(dm, bar)
        section["min_dwell"][kind] = md
        mins[kind] = md["value"]
        fine = DwellMap(controller=kind, h=s.fine_h, grid=dm.grid,
                        rate=np.full_like(dm.rate, np.nan), rho=np.full_like(dm.rho, np.nan),
                        signal=dm.signal, evaluated=0)
        for i in range(len(grid)):
            for j in range(i, len(grid)):
                fine.rho[i, j], fine.rate[i, j] = _signal_rate(
                    kind, scenario, s.fine_h, grid, dm.signal[i][j], grid[i], mats, cache)
                fine.evaluated += 1
        with np.errstate(invalid="ignore"):
            flips = int(np.sum(((fine.rho < 1.0) != (dm.rho < 1.0)) & np.isfinite(dm.rho)))
        section["convergence"][kind] = {
            "max_abs_rate_diff": float(np.nanmax(np.abs(fine.rate - dm.rate))),
            "verdict_changes": flips, "cells": fine.evaluated,
            "min_dwell_fine": min_dwell(fine, bar),
            "largest_bar_tau_d_fine": _largest_bar(fine, tau_d)}
    section["timing"] = {"map_s": t_map, "check_s": time.perf_counter() - t0}
    return section, mins, maps


def theorem_dwell(scenario) -> dict:
    """Theorem 1 (U1) and 2 (U2) tau_d*, published script and exact formula."""
    from controllers.theory import certificate_u1, certificate_u2

    m = scenario_matrices(scenario)
    Q = np.array(scenario.design.Q, dtype=float) if scenario.design.Q is not None \
        else np.eye(m["A"].shape[1])
    sc = scenario.signal_config
    kw = {"delay": scenario.plant.D, "tau_d": sc.tau_d, "tau_d_max": sc.tau_bar_d}
    out = {}
    for method in ("published", "exact"):
        c1 = certificate_u1(m["A"], m["B"], m["K"], m["A_bar"], m["B_bar"], m["K_bar"], Q,
                            method=method, **kw)
        c2 = certificate_u2(m["A"], m["B"], m["K"], Q, method=method, **kw)
        out[method] = {"U1_tau_d_star": c1.tau_d_star, "U2_tau_d_star": c2.tau_d_star,
                       "epsilon_star": c1.epsilon_star}
    return out


def crosschecks(scenario, s: Settings, periodic: dict, progress=None) -> dict:
    """FMU co-simulation checks at ``map_h`` (:mod:`orchestrator.stability.crosscheck`).

    Per controller: the growth of |z| in mode 1 held for ever against the spectral rate,
    and ``is_stable`` for the worst periodic signal of the paper's box and for the
    destabilising signal behind ``min_dwell`` against rho < 1.
    """
    from orchestrator.stability.crosscheck import frozen_growth, periodic_verdict

    h = s.map_h
    mats = scenario_matrices(scenario)
    plant = LiftedPlant.from_modes(mats["A"], mats["B"], mats["D_c"], h)
    out = {"frozen": [], "periodic": []}
    for kind in s.laws:
        fm = frozen_mode(scenario_law(scenario, kind, h, mats=mats), plant, 0)
        out["frozen"].append(frozen_growth(scenario, kind, 1, h, fm.rate))
        box = periodic["paper_box"][kind]
        cases = [(box["signal"], box["tau_d"], box["rho"])]
        md = periodic["min_dwell"][kind]
        destab = (md["destabilising_signal"], md["unstable_below"], md["destabilising_rho"])
        if destab[0] is not None and destab[:2] != cases[0][:2]:
            cases.append(destab)
        for sig, td, rho in cases:
            out["periodic"].append(periodic_verdict(scenario, kind, sig, td, h, rho))
        if progress:
            progress(f"cross-check {kind}")
    return out


@dataclass
class Timing:
    """Wall-clock seconds of each part (busy machines: compare ratios, not absolutes)."""

    frozen_s: float = 0.0
    periodic_s: float = 0.0
    total_s: float = 0.0
    parts: dict = field(default_factory=dict)


def analyse(scenario, settings: Settings | None = None, progress=None) -> tuple[dict, dict]:
    """Run everything; return (the stability.json content, the DwellMap objects)."""
    s = settings or Settings()
    s.check(scenario)
    t = Timing()
    start = time.perf_counter()
    frozen = frozen_analysis(scenario, s, progress)
    t.frozen_s = time.perf_counter() - start
    t1 = time.perf_counter()
    periodic, mins, maps = periodic_analysis(scenario, s, progress)
    t.periodic_s = time.perf_counter() - t1
    t2 = time.perf_counter()
    checks = crosschecks(scenario, s, periodic, progress) if s.crosscheck else None
    crosscheck_s = time.perf_counter() - t2
    theorem = theorem_dwell(scenario)
    t.total_s = time.perf_counter() - start
    settings_d = asdict(s)
    settings_d["grid"] = list(s.grid)
    return ({"h": s.h, "frozen": frozen, "periodic": periodic, "min_dwell": mins,
             "theorem": theorem, "crosscheck": checks, "settings": settings_d,
             "timing": {"frozen_s": t.frozen_s, "periodic_s": t.periodic_s,
                        "crosscheck_s": crosscheck_s, "total_s": t.total_s}}, maps)
