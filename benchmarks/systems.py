"""Random switched systems with stable closed loops, drawn from a fixed seed.

Every benchmark case uses the same recipe so that the numbers depend only on the sizes
(n, m, p, D/h): a mildly unstable nominal matrix A_0 (rightmost eigenvalue at +0.2),
modes A_i = A_0 + 0.1 G_i / sqrt(n), B_i = B_0 + 0.1 H_i with Gaussian G_i, H_i, LQR gains
(Q = I, R = I, u = +K x) for every mode and for the element-wise average pair, and a random
dwell-time switching signal on the grid (tau_d = 0.9 s, bar tau_d = 2.5 s, the paper's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.design import check_hurwitz, elementwise_mean, lqr_gains
from orchestrator.signals import SwitchingSignal

SEED = 20261214
TAU_D = 0.9
TAU_BAR_D = 2.5
H = 1e-3
ABSCISSA = 0.2


@dataclass(frozen=True)
class Case:
    """Sizes of one benchmark case.

    Attributes
    ----------
    n, m, p : int
        States, inputs and modes.
    N : int
        D / h (the plant's delay and the controller's, D = N h).
    h : float
        Communication step.
    """

    n: int
    m: int
    p: int
    N: int
    h: float = H

    @property
    def delay(self) -> float:
        """D = N h."""
        return self.N * self.h

    @property
    def label(self) -> str:
        """Short text naming the sizes."""
        return f"n={self.n} m={self.m} p={self.p} D/h={self.N}"


def inputs_for(n: int) -> int:
    """Number of inputs used with n states: max(1, n // 10)."""
    return max(1, n // 10)


@dataclass(frozen=True)
class System:
    """Modes, gains and averages of one case (shapes as in docs/architecture.md)."""

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    A_bar: np.ndarray
    B_bar: np.ndarray
    K_bar: np.ndarray


def random_system(case: Case, seed: int = SEED) -> System:
    """Draw the modes of ``case`` (same seed and sizes, same system).

    Parameters
    ----------
    case : Case
    seed : int

    Returns
    -------
    System
        Every A_i + B_i K_i and A_bar + B_bar K_bar is Hurwitz.
    """
    rng = np.random.default_rng([seed, case.n, case.m, case.p])
    n, m, p = case.n, case.m, case.p
    A0 = rng.standard_normal((n, n)) / np.sqrt(n)
    A0 -= (np.max(np.linalg.eigvals(A0).real) - ABSCISSA) * np.eye(n)
    B0 = rng.standard_normal((n, m))
    A = A0 + 0.1 * rng.standard_normal((p, n, n)) / np.sqrt(n)
    B = B0 + 0.1 * rng.standard_normal((p, n, m))
    K = lqr_gains(A, B, np.eye(n), np.eye(m))
    A_bar, B_bar = elementwise_mean(A), elementwise_mean(B)
    K_bar = lqr_gains(A_bar, B_bar, np.eye(n), np.eye(m))
    check_hurwitz(A, B, K)
    check_hurwitz(A_bar[None], B_bar[None], K_bar[None])
    return System(A, B, K, A_bar, B_bar, K_bar)


def random_signal(case: Case, horizon: float, seed: int = SEED) -> SwitchingSignal:
    """A dwell-time signal on the grid of ``case`` (tau_d = 0.9, bar tau_d = 2.5) to ``horizon``."""
    rng = np.random.default_rng([seed, case.p, 1])
    return SwitchingSignal.random(case.p, TAU_D, TAU_BAR_D, horizon, rng=rng, grid=case.h,
                                  first_mode=1)


def grid_modes(signal: SwitchingSignal, h: float, steps: int) -> np.ndarray:
    """1-based sigma(t_k) for k = 0 .. steps-1."""
    return np.asarray(signal.modes_on_grid(h, steps), dtype=int)
