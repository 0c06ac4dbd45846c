"""The two systems of the acceptance tests (tests/controller_core, tests/controller_fmu).

The paper's Section 4 example (n = 2, m = 1, p = 3) and a random n = 3, m = 2, p = 4
system with a nonzero input history, with their Python controllers
(:meth:`System.python`) and plant specs, plus the norm-wise comparison of two runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import place_poles

from controllers import exact, predictors
from fmus.controller import zoh
from orchestrator import Scenario, SwitchingSignal

#: Norm-wise relative tolerance of the acceptance test: |a_k - b_k| <= TOL max_k |b_k|.
TOL = 1e-12


@dataclass
class System:
    """A switched plant with gains, averages, a dwell-admissible signal and a history."""

    name: str
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    A_bar: np.ndarray
    B_bar: np.ndarray
    K_bar: np.ndarray
    D: float
    h: float
    tau_d: float
    signal: SwitchingSignal
    x0: np.ndarray
    u_history: np.ndarray
    T: float

    def python(self, kind, *, use_dwell_time=True, discretization="exact", history="own",
               delay=None):
        """The Python controller (``controllers``) of this system."""
        delay = self.D if delay is None else delay
        common = {"delay": delay, "h": self.h, "discretization": discretization}
        hist = {"history": history, "true_delay": self.D if history == "published" else None}
        if kind == "U1":
            return predictors.AveragePredictor(self.A, self.B, self.A_bar, self.B_bar,
                                               self.K_bar, tau_d=self.tau_d,
                                               use_dwell_time=use_dwell_time, **common, **hist)
        if kind == "U2":
            return predictors.AveragingPredictor(self.A, self.B, self.K, tau_d=self.tau_d,
                                                 use_dwell_time=use_dwell_time, **common,
                                                 **hist)
        if kind == "exact":
            return exact.ExactPredictor(self.A, self.B, self.K, signal=self.signal, **common,
                                        **hist)
        if kind == "single-mode":
            return predictors.SingleModePredictor(self.A, self.B, self.K, mode=2, **common)
        return predictors.StateFeedback(self.A, self.B, self.K, h=self.h)

    def plant_spec(self):
        from fmus.spec import PlantSpec

        return PlantSpec(self.A, self.B, self.D, x0=self.x0, u_history=self.u_history)


def paper_system() -> System:
    sc = Scenario.load("paper")
    A_bar, B_bar, K_bar = sc.averages()
    return System("paper", sc.plant.A, sc.plant.B, sc.gains(), A_bar, B_bar, K_bar,
                  sc.plant.D, sc.simulation.h, sc.signal_config.tau_d, sc.signal(),
                  np.array(sc.plant.x0), np.array([0.25]), sc.simulation.T)


def random_system(seed: int = 7) -> System:
    """n = 3, m = 2, p = 4: random modes, gains placing the poles at -1, -2, -3."""
    rng = np.random.default_rng(seed)
    p, n, m = 4, 3, 2
    A = rng.normal(scale=0.3, size=(p, n, n))
    B = rng.normal(size=(p, n, m))
    poles = -np.arange(1.0, n + 1.0)
    K = np.stack([-place_poles(A[i], B[i], poles).gain_matrix for i in range(p)])
    A_bar, B_bar = A.mean(axis=0), B.mean(axis=0)
    K_bar = -place_poles(A_bar, B_bar, poles).gain_matrix
    h = 0.01
    signal = SwitchingSignal.random(p, 0.5, 1.5, 12.0, rng, grid=h)
    return System("random", A, B, K, A_bar, B_bar, K_bar, 0.3, h, 0.5, signal,
                  np.array([0.5, -0.4, 0.3]), np.array([0.2, -0.1]), 6.0)


SYSTEMS = {"paper": paper_system, "random": random_system}


def use_plant_expm(monkeypatch) -> None:
    """Make the Python controllers build their tables from the core's (the plant's) expm.

    scipy's expm and the plant's differ by an ulp or two; the paper's example amplifies
    that through |K_bar e^{A_bar D} B_bar| = 175 into ~2e-12 of the closed-loop state.
    With the same exponential the remaining difference is the rounding of the table
    products and sums, which is what the acceptance test bounds.
    """
    monkeypatch.setattr(predictors, "zoh", zoh)
    monkeypatch.setattr(exact, "zoh", zoh)


def columns(result, base):
    """The columns ``base[1]``, ``base[2]``, ... of a run's data frame, as an array."""
    return result.df[[c for c in result.df.columns if c.startswith(base + "[")]].to_numpy()


def normwise(a, b) -> float:
    """max |a - b| / max |b| over a whole run (a norm-wise relative error)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))
