"""The core's running sums over many refresh periods of an unstable mode.

A running (Horner) window sum multiplies its own rounding errors by E at every step, so
``sums.c`` recomputes it in full every ``CTRL_REFRESH`` = 512 steps. Here U2's running
tails (``direct_max = -1``: every window sum in running form, and at these sizes the cost
model also takes the tails for u) run for 12 refresh periods against the Python
controller, whose u and prediction are direct sums: two nearly equal modes with
eigenvalues 1 +- i, D = 3, h = 0.003 (N = 1000). Each controller closes the loop with its
own exactly discretised plant, driven by the same fixed noise so that the sums never
decay. Over 6000 steps an error left in a sum would grow by e^(1.0 * 18). Both u and the
recorded prediction P are compared: P reads the tails whatever form u takes.

Measured, as a fraction of each one's max: u 2.8e-12 and P 2.1e-12 with the refresh. With
it switched off in throwaway builds (both refresh checks of ``sums.c``): u 1.5e-10 and P
2.9e-10. With the refresh off and u forced to the folded sum (``CTRL_RUNNING_TERMS`` =
10^6): u 8.0e-13, P 4.2e-7. This test's 2e-11 catches both.
"""

from __future__ import annotations

import numpy as np
from core_support import twin
from scipy.linalg import expm
from scipy.signal import place_poles

from controllers.predictors import AveragingPredictor

STEPS, N, H = 6000, 1000, 0.003


def _modes():
    A = np.array([[[1.0, 1.0], [-1.0, 1.0]]] * 2) + 1e-3 * np.arange(2)[:, None, None]
    B = np.array([[[0.0], [1.0]]] * 2)
    K = np.stack([-place_poles(A[i], B[i], [-1.0, -1.5]).gain_matrix for i in range(2)])
    return A, B, K


def _closed_loop(step, E, G, noise):
    """u_k and P_k of a controller ``step(x_k) -> (u_k, P_k)`` driving
    x_{k+1} = E x_k + G u_{k-N} + w_k."""
    x, hist = np.array([1.0, 0.0]), np.zeros((STEPS + N, 1))
    us, Ps = np.zeros((STEPS, 1)), np.zeros((STEPS, 2))
    for k in range(STEPS):
        us[k], Ps[k] = step(k, x)
        hist[k + N] = us[k]
        x = E @ x + G @ hist[k] + noise[k]
    return us, Ps


def _relative(got, want):
    return np.abs(got - want).max() / np.abs(want).max()


def test_running_tails_stay_at_the_direct_sums_over_many_refresh_periods():
    A, B, K = _modes()
    py = AveragingPredictor(A, B, K, delay=N * H, h=H, tau_d=None, use_dwell_time=False)
    core = twin(py, direct_max=-1)
    zoh = expm(np.block([[A[0], B[0]], [np.zeros((1, 3))]]) * H)
    E, G = zoh[:2, :2], zoh[:2, 2:]
    noise = np.random.default_rng(5).standard_normal((STEPS, 2)) * 0.05
    one = np.ones(1, dtype=np.int32)
    py.reset(0.0)
    core.reset(0.0)

    def python_step(k, x):
        return py(k * H, x, 1), py.prediction

    def core_step(k, x):
        u, P, _ = core.step_many(x[None], one)
        return u[0], P[0]

    want_u, want_P = _closed_loop(python_step, E, G, noise)
    got_u, got_P = _closed_loop(core_step, E, G, noise)
    assert np.abs(want_u).max() > 50      # the noise keeps the loop (and the sums) excited
    assert _relative(got_u, want_u) < 2e-11
    assert _relative(got_P, want_P) < 2e-11
