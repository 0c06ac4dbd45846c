"""The core's running sums over many refresh periods of an unstable mode.

A running (Horner) window sum multiplies its own rounding errors by E at every step, so
``sums.c`` recomputes it in full every ``CTRL_REFRESH`` = 512 steps. Here U2's running
tails (``direct_max = -1``, which ``sums_value_all`` moves on together) run for 12 refresh
periods against the Python controller, whose u is the folded direct sum: two nearly equal
modes with eigenvalues 1 +- i, D = 3, h = 0.003 (N = 1000). Each controller closes the loop
with its own exactly discretised plant, driven by the same fixed noise so that the sums
never decay. Over 6000 steps an error left in a sum would grow by e^(1.0 * 18).

Measured: 2.8e-12 of max |u| with the refresh; 1.5e-10 with it switched off (throwaway
builds of the core where the lockstep step, or ``final_part``, never refreshes; each
alone gives 1.5e-10, since the lockstep step hands an old sum to ``final_part``), which
this test's 2e-11 catches.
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
    """u_k of a controller ``step(x_k) -> u_k`` driving x_{k+1} = E x_k + G u_{k-N} + w_k."""
    x, hist = np.array([1.0, 0.0]), np.zeros((STEPS + N, 1))
    us = np.zeros((STEPS, 1))
    for k in range(STEPS):
        us[k] = hist[k + N] = step(k, x)
        x = E @ x + G @ hist[k] + noise[k]
    return us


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
    want = _closed_loop(lambda k, x: py(k * H, x, 1), E, G, noise)
    got = _closed_loop(lambda k, x: core.step_many(x[None], one, record=False)[0], E, G,
                       noise)
    assert np.abs(want).max() > 50        # the noise keeps the loop (and the sums) excited
    error = np.abs(got - want).max() / np.abs(want).max()
    assert error < 2e-11, error
