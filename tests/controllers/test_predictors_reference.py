"""The fast predictors agree with the slow independent reference (reference.py) to 1e-10.

Each controller is driven by random states and random switching sequences (including
switches faster than tau_d and a switch right at the end of the horizon); its own outputs
form a long random input history, which the reference reads back. Every step's u_k and
prediction are compared, in both discretisations and all history alignments.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import reference as ref

from controllers import (
    AveragePredictor,
    AveragingPredictor,
    ExactPredictor,
    SingleModePredictor,
    _tables,
)

H = 0.05
N = 12
TOL = 1e-10


@pytest.fixture(autouse=True, params=["running", "direct"])
def sums(request, monkeypatch):
    """Check both ways of summing a window: the running (Horner) form and one product."""
    size = 0 if request.param == "running" else 10**12
    monkeypatch.setattr(_tables.SlidingSum, "direct_size", size)
    return request.param


def _system(seed):
    rng = np.random.default_rng(seed)
    A, B, K = ref.random_system(rng)
    A_bar = A[0] + 0.05 * rng.normal(size=A[0].shape)
    return rng, A, B, K, A_bar, B[0].copy(), K[0].copy()


def _drive(ctrl, reference_step, *, rng, n, sigmas, steps, u_history, shift, N_c=N):
    run = ref.Run(H, N_c, u_history, shift)
    ctrl.reset(0.0, u_history=u_history)
    worst = 0.0
    for k in range(steps):
        x = rng.normal(size=n)
        s = int(sigmas[k])
        u = ctrl(k * H, x, s)
        run.sigmas.append(s)
        u_ref, P_ref = reference_step(run, k, x)
        scale = max(1.0, np.max(np.abs(u_ref)), np.max(np.abs(P_ref)))
        err = max(np.max(np.abs(u - u_ref)), np.max(np.abs(ctrl.prediction - P_ref))) / scale
        worst = max(worst, err)
        assert err < TOL, f"step {k}: relative error {err:.2e}"
        run.us.append(u)
    return worst


HISTORIES = [("own", None, 0), ("published", (N + 3) * H, 3), ("published", (N - 4) * H, -4)]
DWELL = [(5 * H, True), (15 * H, True), (5 * H, False)]


@pytest.mark.parametrize("discretization", ["exact", "compat"])
@pytest.mark.parametrize("history,true_delay,shift", HISTORIES)
@pytest.mark.parametrize("tau_d,use_dwell", DWELL)
def test_u1_matches_reference(discretization, history, true_delay, shift, tau_d, use_dwell):
    rng, A, B, K, A_bar, B_bar, K_bar = _system(1)
    ctrl = AveragePredictor(A, B, A_bar, B_bar, K_bar, delay=N * H, h=H, tau_d=tau_d,
                            use_dwell_time=use_dwell, discretization=discretization,
                            history=history, true_delay=true_delay)
    n_d = round(tau_d / H)
    step = functools.partial(_u1_step, A=A, B=B, A_bar=A_bar, B_bar=B_bar, K_bar=K_bar,
                             n_d=n_d, use_dwell=use_dwell, compat=discretization == "compat")
    sigmas = ref.random_modes(rng, 3, 70, 1, 14)
    _drive(ctrl, step, rng=rng, n=3, sigmas=sigmas, steps=70,
           u_history=rng.normal(size=2), shift=shift)


def _u1_step(run, k, x, **kw):
    return ref.u1(run, k, x, kw["A"], kw["B"], kw["A_bar"], kw["B_bar"], kw["K_bar"],
                  kw["n_d"], kw["use_dwell"], kw["compat"])


def _u2_step(run, k, x, **kw):
    return ref.u2(run, k, x, kw["A"], kw["B"], kw["K"], kw["n_d"], kw["use_dwell"],
                  kw["compat"])


@pytest.mark.parametrize("discretization", ["exact", "compat"])
@pytest.mark.parametrize("history,true_delay,shift", HISTORIES)
@pytest.mark.parametrize("tau_d,use_dwell", DWELL)
def test_u2_matches_reference(discretization, history, true_delay, shift, tau_d, use_dwell):
    rng, A, B, K, *_ = _system(2)
    ctrl = AveragingPredictor(A, B, K, delay=N * H, h=H, tau_d=tau_d,
                              use_dwell_time=use_dwell, discretization=discretization,
                              history=history, true_delay=true_delay)
    step = functools.partial(_u2_step, A=A, B=B, K=K, n_d=round(tau_d / H),
                             use_dwell=use_dwell, compat=discretization == "compat")
    sigmas = ref.random_modes(rng, 3, 70, 1, 14)
    _drive(ctrl, step, rng=rng, n=3, sigmas=sigmas, steps=70,
           u_history=rng.normal(size=2), shift=shift)


@pytest.mark.parametrize("discretization", ["exact", "compat"])
@pytest.mark.parametrize("history,true_delay,shift", HISTORIES)
def test_exact_predictor_matches_reference(discretization, history, true_delay, shift):
    rng, A, B, K, *_ = _system(3)
    steps = 70
    sigmas = ref.random_modes(rng, 3, steps + N + 2, 1, 9)
    sigmas[steps + N - 1:] = sigmas[steps + N - 2] % 3 + 1
    signal = ref.signal_from_steps(sigmas, H)
    ctrl = ExactPredictor(A, B, K, delay=N * H, h=H, signal=signal,
                          discretization=discretization, history=history,
                          true_delay=true_delay)

    def step(run, k, x):
        return ref.exact(run, k, x, A, B, K, lambda q: int(sigmas[q]),
                         discretization == "compat")

    _drive(ctrl, step, rng=rng, n=3, sigmas=sigmas, steps=steps,
           u_history=rng.normal(size=2), shift=shift)


@pytest.mark.parametrize("discretization", ["exact", "compat"])
@pytest.mark.parametrize("mode", [1, 3])
def test_single_mode_matches_reference(discretization, mode):
    rng, A, B, K, *_ = _system(4)
    ctrl = SingleModePredictor(A, B, K, mode=mode, delay=N * H, h=H,
                               discretization=discretization)

    def step(run, k, x):
        return ref.single_mode(run, k, x, A, B, K, mode - 1, discretization == "compat")

    sigmas = ref.random_modes(rng, 3, 50, 1, 14)
    _drive(ctrl, step, rng=rng, n=3, sigmas=sigmas, steps=50,
           u_history=rng.normal(size=2), shift=0)


@pytest.mark.parametrize("discretization", ["exact", "compat"])
def test_binary_power_path_matches_reference(monkeypatch, discretization):
    """With no room for power tables, E^q v goes through repeated squaring."""
    monkeypatch.setattr(_tables, "TABLE_BYTES", 0)
    rng, A, B, K, *_ = _system(5)
    ctrl = AveragingPredictor(A, B, K, delay=N * H, h=H, tau_d=7 * H,
                              discretization=discretization)
    assert ctrl._seven_powers[0].table is None
    step = functools.partial(_u2_step, A=A, B=B, K=K, n_d=7, use_dwell=True,
                             compat=discretization == "compat")
    _drive(ctrl, step, rng=rng, n=3, sigmas=ref.random_modes(rng, 3, 60, 3, 20), steps=60,
           u_history=np.zeros(2), shift=0)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["U1", "U2"])
@pytest.mark.parametrize("discretization", ["exact", "compat"])
def test_long_history_matches_reference(kind, discretization):
    """A longer horizon (N = 40) over 10 horizons of random switching with long dwells."""
    rng, A, B, K, A_bar, B_bar, K_bar = _system(6)
    N_long = 40
    common = dict(delay=N_long * H, h=H, tau_d=25 * H, discretization=discretization)
    compat = discretization == "compat"
    if kind == "U1":
        ctrl = AveragePredictor(A, B, A_bar, B_bar, K_bar, **common)
        step = functools.partial(_u1_step, A=A, B=B, A_bar=A_bar, B_bar=B_bar, K_bar=K_bar,
                                 n_d=25, use_dwell=True, compat=compat)
    else:
        ctrl = AveragingPredictor(A, B, K, **common)
        step = functools.partial(_u2_step, A=A, B=B, K=K, n_d=25, use_dwell=True,
                                 compat=compat)
    _drive(ctrl, step, rng=rng, n=3, sigmas=ref.random_modes(rng, 3, 400, 10, 60),
           steps=400, u_history=rng.normal(size=2), shift=0, N_c=N_long)


@pytest.mark.parametrize("discretization", ["exact", "compat"])
def test_running_dwell_sum_does_not_drift_over_a_long_window(discretization):
    """Updating S_k of (7) in place over 3000 steps equals recomputing it at every step.

    So does the Horner form of the recorded prediction (refreshed every 512 steps).

    The switch at k = 4500 opens a dwell window whose (7) sum runs over the controller's own
    outputs u_500 .. u_3499 (not the constant history).
    """
    rng, A, B, K, *_ = _system(7)
    h, N_long, n_d, k_switch = 1e-3, 4000, 3000, 4500
    make = functools.partial(AveragingPredictor, A, B, K, delay=N_long * h, h=h,
                             tau_d=n_d * h, discretization=discretization)
    running, fresh = make(), make()
    u_hist = rng.normal(size=2)
    running.reset(0.0, u_history=u_hist)
    fresh.reset(0.0, u_history=u_hist)
    keys = set()
    for k in range(k_switch + n_d + 10):
        x = rng.normal(size=3)
        sigma = 1 if k < k_switch else 2
        fresh._S_key = None  # force the full sum of (7)
        u_run, u_fresh = running(k * h, x, sigma), fresh(k * h, x, sigma)
        scale = max(1.0, np.abs(u_fresh).max())
        np.testing.assert_allclose(u_run, u_fresh, rtol=0, atol=1e-10 * scale)
        for S in fresh._tail_sums + fresh._seven_sums:
            S.clear()  # and the full sums of the recorded prediction
        P_fresh = fresh.prediction
        np.testing.assert_allclose(running.prediction, P_fresh, rtol=0,
                                   atol=1e-10 * max(1.0, np.abs(P_fresh).max()))
        if k_switch + 1 <= k < k_switch + n_d:
            keys.add(running._S_key)
    assert keys == {(k_switch + n_d, 1)}


@pytest.mark.parametrize("history,true_delay,shift", HISTORIES)
@pytest.mark.parametrize("discretization", ["exact", "compat"])
def test_prediction_refresh_and_skipped_reads(monkeypatch, history, true_delay, shift,
                                              discretization):
    """Frequent full refreshes, and reads skipped at some steps, still match the reference."""
    monkeypatch.setattr(_tables.SlidingSum, "refresh", 3)
    rng, A, B, K, *_ = _system(8)
    ctrl = AveragingPredictor(A, B, K, delay=N * H, h=H, tau_d=15 * H,
                              discretization=discretization, history=history,
                              true_delay=true_delay)
    run = ref.Run(H, N, np.ones(2), shift)
    ctrl.reset(0.0, u_history=np.ones(2))
    sigmas = ref.random_modes(rng, 3, 80, 1, 20)
    for k in range(80):
        x = rng.normal(size=3)
        u = ctrl(k * H, x, int(sigmas[k]))
        run.sigmas.append(int(sigmas[k]))
        u_ref, P_ref = ref.u2(run, k, x, A, B, K, 15, True, discretization == "compat")
        if k % 7 != 3:
            scale = max(1.0, np.abs(P_ref).max())
            np.testing.assert_allclose(ctrl.prediction, P_ref, rtol=0, atol=TOL * scale)
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=TOL * max(1.0, np.abs(u_ref).max()))
        run.us.append(u)


@pytest.mark.parametrize("history,true_delay,shift", HISTORIES)
@pytest.mark.parametrize("discretization", ["exact", "compat"])
def test_exact_predictor_running_segments_match_full_sums(history, true_delay, shift,
                                                          discretization):
    """Over 2000 steps (many refreshes, switches entering and leaving the horizon), the
    running segment sums of the exact predictor equal sums recomputed at every step."""
    rng, A, B, K, *_ = _system(9)
    h, N_long, steps = 1e-3, 60, 2000
    sigmas = ref.random_modes(rng, 3, steps + 2 * N_long, 5, 40)
    signal = ref.signal_from_steps(sigmas, h)
    make = functools.partial(ExactPredictor, A, B, K, delay=N_long * h, h=h, signal=signal,
                             discretization=discretization, history=history,
                             true_delay=None if true_delay is None else (N_long + shift) * h)
    running, fresh = make(), make()
    for k in range(steps):
        x = rng.normal(size=3)
        fresh._interior = {}
        for S in fresh._first_sums + fresh._last_sums:
            S.clear()
        u_run, u_fresh = running(k * h, x, int(sigmas[k])), fresh(k * h, x, int(sigmas[k]))
        scale = max(1.0, np.abs(u_fresh).max(), np.abs(fresh.prediction).max())
        np.testing.assert_allclose(u_run, u_fresh, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(running.prediction, fresh.prediction, rtol=0,
                                   atol=1e-10 * scale)
