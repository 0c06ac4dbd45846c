"""Periodic switching: interval transfers, monodromy radii, the (tau_d, bar tau_d) map.

A periodic signal is a cyclic word of modes (s_1, .., s_r), no two cyclically adjacent
modes equal, with dwell times (T_1, .., T_r) (multiples of h). t = 0 is a switch, and the
controller's dwell logic (5)-(6) restarts at every switch, so the lifted loop over one
interval of mode s and n = T / h steps is

    Pi(s, n) = F_s^{n - n_d} W_s(n_d),   W_s(n_d) = T_s(1) T_s(2) ... T_s(n_d),

with T_s(j) the step with n_tau = min(j, N) (the first step after the switch has
n_tau = n_d) and F_s the frozen step (n < n_d: the first n factors of the window). The
monodromy over a period is Pi(s_r, n_r) ... Pi(s_1, n_1); the periodic loop is stable
exactly when its spectral radius is < 1. Rates ln(rho) / period (1/s) make periods of
different lengths comparable.

The exact predictor with D = D_c predicts x(t + D) exactly, so after N steps
x_{k+N+1} = (Phi + Gamma K)_{sigma_{k+N}} x_{k+N}: its monodromy's nonzero spectrum is that
of the n x n product prod (Phi_s + Gamma_s K_s)^{n_s} (checked against the lifted
monodromy in ``tests/stability``), which is what :func:`exact_interval` uses.

Signals of a map cell (a, b) (grid indices i <= j, the controller's tau_d = a): every word
of length 2 with all dwell pairs from the grid within [a, b], and every word of length 3
and 4 with dwells in {a, b}.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from orchestrator.stability.lifted import LiftedLoop

__all__ = ["cyclic_words", "IntervalTransfers", "exact_interval", "monodromy_rate",
           "DwellMap", "dwell_map"]


def cyclic_words(p: int, max_len: int = 4) -> list[tuple[int, ...]]:
    """Mode words (0-based) of length 2..max_len, no equal cyclic neighbours, up to rotation."""
    out = []
    for r in range(2, max_len + 1):
        for w in itertools.product(range(p), repeat=r):
            if any(w[i] == w[(i + 1) % r] for i in range(r)):
                continue
            if w == min(w[i:] + w[:i] for i in range(r)):
                out.append(w)
    return out


class IntervalTransfers:
    """Dense Pi(s, n) of the lifted loop for dwell steps on a grid and several tau_d.

    Parameters
    ----------
    law : LinearLaw
        With tables up to n_tau = N (built with tau_d >= D_c).
    plant : LiftedPlant
    grid_steps : sequence of int
        Dwell times in steps, ascending, equally spaced (g, 2g, ...) or any ascending set
        whose differences are multiples of its first difference.
    """

    def __init__(self, law, plant, grid_steps):
        self.law, self.plant = law, plant
        self.loop = LiftedLoop(plant, law.lags)
        self.grid = np.asarray(grid_steps, dtype=int)
        self.p = plant.Phi.shape[0]
        d = self.loop.dim
        self._windows = {}     # (s, n_d) -> W_s(n_d)
        self._frozen = [self.loop.matrix(law.step(0, s), s).toarray() for s in range(self.p)]
        self._powers = [{0: np.eye(d)} for _ in range(self.p)]
        on_grid = set(self.grid.tolist())
        for s in range(self.p):
            W = np.eye(d)
            for j in range(1, int(self.grid[-1]) + 1):
                # W_s(j) = W_s(j - 1) T_s(j): the step with n_tau = j comes first in time
                T = self.loop.matrix(law.step(min(j, law.N), s), s)
                W = np.asarray((T.T @ W.T).T)
                if j in on_grid:
                    self._windows[(s, j)] = W

    def _power(self, s, e):
        cache = self._powers[s]
        if e not in cache:
            cache[e] = np.linalg.matrix_power(self._frozen[s], e)
        return cache[e]

    def transfer(self, s: int, n: int, n_d: int) -> np.ndarray:
        """Pi(s, n) for a controller with tau_d = n_d h (n, n_d on the grid, n >= n_d)."""
        if n < n_d:
            raise ValueError(f"dwell {n} steps < tau_d {n_d} steps")
        return self._power(s, n - n_d) @ self._windows[(s, n_d)]


def exact_interval(plant, K, s: int, n: int) -> np.ndarray:
    """(Phi_s + Gamma_s K_s)^n: the exact predictor's interval transfer on x (D = D_c)."""
    return np.linalg.matrix_power(plant.Phi[s] + plant.G_new[s] @ K[s], n)


def monodromy_rate(blocks, period: float) -> tuple[float, float]:
    """(rho, ln(rho) / period) of the product blocks[-1] @ ... @ blocks[0]."""
    M = blocks[0]
    for B in blocks[1:]:
        M = B @ M
    rho = float(np.max(np.abs(np.linalg.eigvals(M))))
    return rho, (math.log(rho) / period if rho > 0 else -math.inf)


@dataclass
class DwellMap:
    """Worst periodic signal per cell of the (tau_d, bar tau_d) grid.

    ``rate[i, j]`` (1/s) and ``rho[i, j]`` belong to the worst signal with all dwells in
    [grid[i], grid[j]] (NaN for j < i); ``signal[i][j]`` is (modes 1-based, dwells in s).
    """

    controller: str
    h: float
    grid: np.ndarray
    rate: np.ndarray
    rho: np.ndarray
    signal: list
    evaluated: int

    def stable(self) -> np.ndarray:
        """Boolean map rho < 1 (False on empty cells)."""
        with np.errstate(invalid="ignore"):
            return self.rho < 1.0


def _candidates(words, i, j):
    """(word, dwell index tuple) of cell (i, j) (see the module docstring)."""
    for w in words:
        if len(w) == 2:
            continue
        for idx in itertools.product((i, j) if i != j else (i,), repeat=len(w)):
            yield w, idx


def dwell_map(name, law, plant, grid, *, K=None, words=None) -> DwellMap:
    """The map of worst monodromy rates for U1/U2 (``law``) or the exact predictor (K).

    Parameters
    ----------
    name : str
    law : LinearLaw or None
        U1/U2 law with tables up to n_tau = N; None for the exact predictor.
    plant : LiftedPlant
        With D = D_c for the exact predictor.
    grid : sequence of float
        Dwell grid (s), ascending, multiples of h.
    K : ndarray, optional
        Gains of the exact predictor.
    """
    h = plant.h
    p = plant.Phi.shape[0]
    steps = [int(round(g / h)) for g in grid]
    words = cyclic_words(p) if words is None else words
    G = len(steps)
    if law is not None:
        tr = IntervalTransfers(law, plant, steps)

        def block(s, jt, ia):
            return tr.transfer(s, steps[jt], steps[ia])
    else:
        cache = {}

        def block(s, jt, ia):
            if (s, jt) not in cache:
                cache[(s, jt)] = exact_interval(plant, K, s, steps[jt])
            return cache[(s, jt)]
    rate = np.full((G, G), np.nan)
    rho = np.full((G, G), np.nan)
    sig = [[None] * G for _ in range(G)]
    count = 0
    pairs = [w for w in words if len(w) == 2]
    for i in range(G):
        # length 2: every dwell pair >= grid[i], binned by its larger index
        best = [(-math.inf, math.nan, None)] * G
        for w in pairs:
            for j1 in range(i, G):
                for j2 in range(i, G):
                    r, lr = monodromy_rate([block(w[0], j1, i), block(w[1], j2, i)],
                                           grid[j1] + grid[j2])
                    count += 1
                    jm = max(j1, j2)
                    if lr > best[jm][0]:
                        best[jm] = (lr, r, (w, (j1, j2)))
        cell = (-math.inf, math.nan, None)    # cumulative: [a, b] contains [a, b']
        for j in range(i, G):
            if best[j][0] > cell[0]:
                cell = best[j]
            for w, idx in _candidates(words, i, j):
                r, lr = monodromy_rate([block(s, jt, i) for s, jt in zip(w, idx)],
                                       sum(grid[t] for t in idx))
                count += 1
                if lr > cell[0]:
                    cell = (lr, r, (w, idx))
            rate[i, j], rho[i, j] = cell[0], cell[1]
            w, idx = cell[2]
            sig[i][j] = {"modes": [s + 1 for s in w], "dwells": [float(grid[t]) for t in idx]}
    return DwellMap(controller=name, h=h, grid=np.asarray(grid, dtype=float), rate=rate,
                    rho=rho, signal=sig, evaluated=count)
