"""Closed forms: classical predictor feedback with one mode, and exact prediction when tau >= D_c.

The plant is simulated here with plain NumPy (exact zero-order hold from
``scipy.signal.cont2discrete``, delay N steps, no FMU): x_{k+1} = Phi_{sigma_k} x_k +
Gamma_{sigma_k} u_{k-N}, u_j = u_history for j < 0.

With one mode and D_c = D, every predictor here returns P_k = x_{k+N}, so
u_k = K x_{k+N} and, for k >= N, u_{k-N} = K x_k: the sampled closed loop is then exactly
x_{k+1} = (Phi(h) + Gamma(h) K) x_k, the delay-free ZOH-discretised loop (whose eigenvalues
are those of Phi + Gamma K, not e^{(A + B K) h}: the latter holds only to O(h^2)).
"""

from __future__ import annotations

import numpy as np
import pytest
import reference as ref
from scipy.signal import cont2discrete

from controllers import (
    AveragePredictor,
    AveragingPredictor,
    ExactPredictor,
    SingleModePredictor,
    StateFeedback,
)

H = 0.02


def _zoh(A, B, h):
    n, m = B.shape
    Phi, Gam, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, m))), h, method="zoh")
    return Phi, Gam


def simulate(ctrl, A, B, sigmas, N, x0, steps, u_history):
    """Closed loop with the delayed ZOH plant; returns states, inputs, predictions, taus."""
    disc = [_zoh(A[i], B[i], H) for i in range(len(A))]
    m = B.shape[2]
    ctrl.reset(0.0, x0=x0, u_history=u_history)
    xs, us, preds, taus = [np.array(x0, float)], [], [], []
    for k in range(steps):
        x = xs[-1]
        u = ctrl(k * H, x, int(sigmas[k]))
        us.append(u)
        preds.append(ctrl.prediction.copy())
        taus.append(ctrl.tau)
        u_applied = us[k - N] if k >= N else np.full(m, u_history)
        Phi, Gam = disc[int(sigmas[k]) - 1]
        xs.append(Phi @ x + Gam @ u_applied)
    return np.array(xs), np.array(us), np.array(preds), np.array(taus)


@pytest.fixture
def one_mode():
    rng = np.random.default_rng(7)
    A, B, K = ref.random_system(rng, p=1, n=3, m=2, scale=0.8)
    return A, B, K


def _one_mode_controllers(A, B, K, N):
    D = N * H
    signal = ref.Signal([0.0], [1])
    return {
        "U1": AveragePredictor(A, B, A[0], B[0], K[0], delay=D, h=H, tau_d=7 * H),
        "U1-no-dwell": AveragePredictor(A, B, A[0], B[0], K[0], delay=D, h=H, tau_d=None,
                                        use_dwell_time=False),
        "U2": AveragingPredictor(A, B, K, delay=D, h=H, tau_d=7 * H),
        "exact": ExactPredictor(A, B, K, delay=D, h=H, signal=signal),
        "single": SingleModePredictor(A, B, K, mode=1, delay=D, h=H),
    }


def test_one_mode_all_predictors_are_classical_predictor_feedback(one_mode):
    A, B, K = one_mode
    N, steps = 25, 120
    x0, u_hist = np.array([1.0, -0.5, 0.3]), np.array([0.2, -0.1])
    runs = {name: simulate(c, A, B, np.ones(steps, int), N, x0, steps, u_hist)
            for name, c in _one_mode_controllers(A, B, K, N).items()}
    xs, us, preds, _ = runs["exact"]
    for name, (xs_i, us_i, preds_i, _) in runs.items():
        np.testing.assert_allclose(us_i, us, rtol=1e-10, atol=1e-12, err_msg=name)
        # the prediction made at t_k is the state reached at t_k + D
        np.testing.assert_allclose(preds_i[:steps - N + 1], xs_i[N:steps + 1], rtol=1e-10,
                                   atol=1e-12, err_msg=name)


def test_one_mode_sampled_loop_is_the_delay_free_discretised_loop(one_mode):
    A, B, K = one_mode
    N, steps = 25, 150
    Phi, Gam = _zoh(A[0], B[0], H)
    Phi_cl = Phi + Gam @ K[0]
    for name, ctrl in _one_mode_controllers(A, B, K, N).items():
        xs, *_ = simulate(ctrl, A, B, np.ones(steps, int), N, np.array([1.0, -0.5, 0.3]),
                          steps, np.array([0.2, -0.1]))
        for k in range(N, steps):
            np.testing.assert_allclose(xs[k + 1], Phi_cl @ xs[k], rtol=1e-9,
                                       atol=1e-12 * np.abs(xs[k]).max(), err_msg=name)
        # before t = D the loop is open (u_history still acting): not the same map
        assert np.abs(xs[1] - Phi_cl @ xs[0]).max() > 1e-6


def test_closed_loop_eigenvalues_are_stable_and_close_to_continuous(one_mode):
    """The sampled loop's eigenvalues are those of Phi + Gamma K = e^{(A + B K) h} + O(h^2)."""
    A, B, K = one_mode
    Phi, Gam = _zoh(A[0], B[0], H)
    lam = np.sort_complex(np.linalg.eigvals(Phi + Gam @ K[0]))
    lam_c = np.sort_complex(np.exp(np.linalg.eigvals(A[0] + B[0] @ K[0]) * H))
    assert np.all(np.abs(lam) < 1)
    np.testing.assert_allclose(lam, lam_c, atol=50 * H**2)


@pytest.mark.parametrize("kind", ["U1", "U2"])
def test_prediction_is_exact_when_tau_reaches_the_delay(kind):
    """D_c <= tau_d and a signal with dwell >= tau_d: tau = D_c gives x(t + D_c) exactly."""
    rng = np.random.default_rng(11)
    A, B, K = ref.random_system(rng, p=3, n=3, m=2, scale=0.5)
    N, n_d, steps = 10, 16, 200
    sigmas = ref.random_modes(rng, 3, steps, n_d, 40)
    A_bar = A[0] + 0.05
    common = dict(delay=N * H, h=H, tau_d=n_d * H)
    if kind == "U1":
        ctrl = AveragePredictor(A, B, A_bar, B[0], K[0], **common)
    else:
        ctrl = AveragingPredictor(A, B, K, **common)
    xs, _, preds, taus = simulate(ctrl, A, B, sigmas, N, np.array([1.0, 2.0, -1.0]),
                                  steps, np.array([0.5, 0.0]))
    full = np.flatnonzero(np.isclose(taus, N * H))
    full = full[full + N <= steps]
    assert len(full) > 30
    assert np.all(taus <= N * H + 1e-12)
    for k in full:
        np.testing.assert_allclose(preds[k], xs[k + N], rtol=1e-10,
                                   atol=1e-12 * np.abs(xs[k + N]).max())
    # and where tau < D_c, the average part makes the prediction inexact
    partial = np.flatnonzero(taus < N * H - 1e-12)
    partial = partial[partial + N <= steps]
    assert max(np.abs(preds[k] - xs[k + N]).max() for k in partial) > 1e-6


def test_tau_follows_the_dwell_logic():
    """tau(t_k) = max(0, tau_0 + tau_d - t_k), reset at each switch, t0 counted."""
    A, B, K = ref.PAPER_A, ref.PAPER_B, ref.PAPER_K
    ctrl = AveragingPredictor(A, B, K, delay=1.0, h=0.1, tau_d=0.3)
    sigmas = [1, 1, 1, 1, 1, 2, 2, 3, 3, 3, 3, 3]
    taus = []
    for k, s in enumerate(sigmas):
        ctrl(k * 0.1, np.zeros(2), s)
        taus.append(ctrl.tau)
    expected = [0.3, 0.2, 0.1, 0, 0, 0.3, 0.2, 0.3, 0.2, 0.1, 0, 0]
    np.testing.assert_allclose(taus, expected, atol=1e-12)
    off = AveragingPredictor(A, B, K, delay=1.0, h=0.1, tau_d=0.3, use_dwell_time=False)
    assert off(0.0, np.zeros(2), 1) is not None and off.tau == 0.0


def test_tau_is_capped_at_the_delay_when_the_dwell_time_is_longer():
    ctrl = AveragePredictor(ref.PAPER_A, ref.PAPER_B, ref.PAPER_A_BAR, ref.PAPER_B_BAR,
                            ref.PAPER_K_BAR, delay=0.2, h=0.1, tau_d=0.5)
    taus = []
    for k in range(7):
        ctrl(k * 0.1, np.zeros(2), 1)
        taus.append(ctrl.tau)
    np.testing.assert_allclose(taus, [0.2, 0.2, 0.2, 0.2, 0.1, 0, 0], atol=1e-12)


def test_state_feedback_and_reset():
    A, B, K = ref.PAPER_A, ref.PAPER_B, ref.PAPER_K
    ctrl = StateFeedback(A, B, K, h=0.01)
    x = np.array([0.3, -2.0])
    np.testing.assert_allclose(ctrl(0.0, x, 2), K[1] @ x)
    np.testing.assert_allclose(ctrl.prediction, x)
    assert ctrl.delay == 0.0 and ctrl.tau == 0.0
    ctrl.reset(5.0)
    np.testing.assert_allclose(ctrl(5.0, x, 3), K[2] @ x)


def test_reset_restores_the_initial_behaviour():
    A, B, K = ref.PAPER_A, ref.PAPER_B, ref.PAPER_K
    ctrl = AveragingPredictor(A, B, K, delay=0.05, h=0.01, tau_d=0.02)
    rng = np.random.default_rng(3)
    xs, sig = rng.normal(size=(30, 2)), ref.random_modes(rng, 3, 30, 1, 5)
    first = [ctrl(k * 0.01, xs[k], sig[k]) for k in range(30)]
    ctrl.reset(0.0)
    again = [ctrl(k * 0.01, xs[k], sig[k]) for k in range(30)]
    np.testing.assert_array_equal(first, again)


def test_u_history_enters_the_predictions():
    """The constant input before t0 is part of the window at the first steps."""
    A, B, K = ref.PAPER_A, ref.PAPER_B, ref.PAPER_K
    ctrl = AveragingPredictor(A, B, K, delay=0.05, h=0.01, tau_d=0.02)
    ctrl.reset(0.0, u_history=0.0)
    u0 = ctrl(0.0, np.ones(2), 1)
    ctrl.reset(0.0, u_history=1.0)
    u1 = ctrl(0.0, np.ones(2), 1)
    assert abs(u1[0] - u0[0]) > 1e-3


def test_describe_is_plain_data():
    import json

    ctrl = AveragePredictor(ref.PAPER_A, ref.PAPER_B, ref.PAPER_A_BAR, ref.PAPER_B_BAR,
                            ref.PAPER_K_BAR, delay=1.0, h=1e-3, tau_d=0.9,
                            discretization="compat")
    d = ctrl.describe()
    json.dumps(d)
    assert d["name"] == "U1" and d["tau_d"] == pytest.approx(0.9)
    assert d["discretization"] == "compat" and d["history"] == "own"
    assert d["K_bar"] == [[-11.7782, -7.7318]]
