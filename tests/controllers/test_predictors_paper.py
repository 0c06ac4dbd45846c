"""The paper's example (Section 4) stabilizes in closed loop; long delays fit in memory."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
import reference as ref
from scipy.signal import cont2discrete

from controllers import (
    AveragePredictor,
    AveragingPredictor,
    ControllerInputs,
    ExactPredictor,
    registry,
)

A, B, K = ref.PAPER_A, ref.PAPER_B, ref.PAPER_K
H, D, TAU_D, T = 1e-3, 1.0, 0.9, 10.0


def _paper_like_signal(seed=0):
    """Dwell times drawn in [tau_d, bar tau_d] = [0.9, 3], on the 1e-3 grid."""
    rng = np.random.default_rng(seed)
    instants, modes = [0.0], [1]
    while instants[-1] < T + 2 * D:
        instants.append(round(instants[-1] + rng.uniform(TAU_D, 3.0), 3))
        modes.append(int(rng.choice([q for q in (1, 2, 3) if q != modes[-1]])))
    return ref.Signal(instants, modes)


def _closed_loop(ctrl, signal, steps):
    N = round(D / H)
    disc = [cont2discrete((A[i], B[i], np.eye(2), np.zeros((2, 1))), H, method="zoh")[:2]
            for i in range(3)]
    grid = np.asarray(signal.modes)[np.searchsorted(signal.instants,
                                                    np.arange(steps) * H + 1e-9) - 1]
    x, us = np.array([1.0, -1.0]), []
    J = 0.0
    for k in range(steps):
        s = int(grid[k])
        u = ctrl(k * H, x, s)
        us.append(u)
        J += H * (x @ x + u @ u)
        Phi, Gam = disc[s - 1]
        x = Phi @ x + Gam @ (us[k - N] if k >= N else np.zeros(1))
    return x, J


@pytest.fixture(scope="module")
def signal():
    return _paper_like_signal()


def _make(kind, signal):
    inputs = ControllerInputs(A=A, B=B, K=K, h=H, delay=D, tau_d=TAU_D, signal=signal, mode=1,
                              averages=(ref.PAPER_A_BAR, ref.PAPER_B_BAR, ref.PAPER_K_BAR))
    return registry.build(kind, inputs)


@pytest.mark.parametrize("kind", ["U1", "U2", "exact"])
def test_paper_example_constructs_and_stabilizes(kind, signal):
    steps = round(T / H)
    x, J = _closed_loop(_make(kind, signal), signal, steps)
    assert np.linalg.norm(x) < 0.5
    assert 100 < J < 1000


def test_paper_example_exact_predictor_beats_the_averages(signal):
    steps = round(T / H)
    J = {kind: _closed_loop(_make(kind, signal), signal, steps)[1] for kind in ("U1", "exact")}
    assert J["exact"] < J["U1"]


def test_paper_example_baselines_run(signal):
    steps = 2000
    for kind in ("state-feedback", "single-mode"):
        x, _ = _closed_loop(_make(kind, signal), signal, steps)
        assert np.all(np.isfinite(x))


def _big_system(p=2, n=50, m=1, seed=0):
    rng = np.random.default_rng(seed)
    A = -np.eye(n) + 0.1 * rng.normal(size=(p, n, n)) / np.sqrt(n)
    B = rng.normal(size=(p, n, m))
    K = -0.1 * np.transpose(B, (0, 2, 1))
    return A, B, K


@pytest.mark.parametrize("kind", ["U1", "U2", "exact"])
def test_long_delay_fits_in_memory(kind):
    """n = 50, D_c / h = 1e5: construct and step within a few hundred MB."""
    A_, B_, K_ = _big_system()
    n, h = 50, 1e-5
    tracemalloc.start()
    try:
        if kind == "U1":
            ctrl = AveragePredictor(A_, B_, A_[0], B_[0], K_[0], delay=1.0, h=h, tau_d=0.5)
        elif kind == "U2":
            ctrl = AveragingPredictor(A_, B_, K_, delay=1.0, h=h, tau_d=0.5)
        else:
            ctrl = ExactPredictor(A_, B_, K_, delay=1.0, h=h,
                                  signal=ref.Signal([0.0, 0.3, 0.9], [1, 2, 1]))
        rng = np.random.default_rng(1)
        for k in range(5):
            u = ctrl(k * h, rng.normal(size=n), 1 if kind == "exact" or k < 3 else 2)
            assert np.all(np.isfinite(u)) and np.all(np.isfinite(ctrl.prediction))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 400 * 2**20, f"peak {peak / 2**20:.0f} MB"
    assert ctrl.nbytes < 250 * 2**20
