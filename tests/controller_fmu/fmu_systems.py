"""The two systems of the acceptance tests (as tests/controller_core): the paper's
Section 4 example and a random n = 3, m = 2, p = 4 system with a nonzero input history,
with their Python controllers, plus helpers to compare two runs."""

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

    def python(self, kind, *, use_dwell_time=True, discretization="exact"):
        """The Python controller (``controllers``) of this system."""
        common = {"delay": self.D, "h": self.h, "discretization": discretization}
        if kind == "U1":
            return predictors.AveragePredictor(self.A, self.B, self.A_bar, self.B_bar,
                                               self.K_bar, tau_d=self.tau_d,
                                               use_dwell_time=use_dwell_time, **common)
        if kind == "U2":
            return predictors.AveragingPredictor(self.A, self.B, self.K, tau_d=self.tau_d,
                                                 use_dwell_time=use_dwell_time, **common)
        return exact.ExactPredictor(self.A, self.B, self.K, signal=self.signal, **common)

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
    """Build the Python controllers' tables from the plant's expm (as the FMU does).

    scipy's expm and the plant's differ by an ulp or two, which the paper's example
    amplifies to ~2e-12 of the closed-loop state (tests/controller_core/conftest.py).
    """
    monkeypatch.setattr(predictors, "zoh", zoh)
    monkeypatch.setattr(exact, "zoh", zoh)


def columns(result, base):
    return result.df[[c for c in result.df.columns if c.startswith(base + "[")]].to_numpy()


def normwise(a, b) -> float:
    """max |a - b| / max |b| over a whole run (a norm-wise relative error)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))
