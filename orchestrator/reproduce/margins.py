"""Stability margins of the delay mismatch: a bisection on whole steps, and its driving.

:class:`MarginSearch` is a state machine (it proposes delays and is told the verdicts), so
that the searches of every controller, history and side share one batch of simulations per
round (:func:`run_searches`); the verdicts come from
:func:`orchestrator.results.is_stable` through the runner of
:mod:`orchestrator.reproduce.execution`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import pandas as pd

from orchestrator.reproduce.plan import (
    MARGIN_COLUMNS,
    MISMATCH_CONTROLLERS,
    Plan,
    grid_steps,
    mismatch_spec,
)
from swdelay.constants import HISTORIES

if TYPE_CHECKING:
    from orchestrator.reproduce.execution import Runner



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

