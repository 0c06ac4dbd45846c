"""The published MATLAB algorithm of Section 4, transcribed to NumPy.

The authors' scripts (public repository KatsanikJr/stabilization-long-input-delay,
folders ``Section_4_1`` to ``Section_4_3``) simulate plant (1) with forward Euler and
evaluate every predictor integral with a left Riemann sum over a grid of step ``h``. This
module re-states that algorithm, independently of the FMU and of :mod:`controllers`, so
that it can serve as

- an oracle for the ``compat`` pipeline (Euler FMU + ``discretization="compat"``
  controllers must reproduce it to rounding), and
- the naive baseline of ``benchmarks/`` (every step recomputes each predictor sum over the
  whole window).

Index conventions (0-based): x_k = X(t_k), t_k = k h; u_k is the control computed at step k
from x_k; the plant update is X_{k+1} = X_k + h (A_{s_k} X_k + B_{s_k} u_{k-N}) with
N = D/h and u_j = 0 for j < 0. Inside the controller sums the control of the current step is
still 0. See docs/architecture.md, "Compat discretisation", for the formulas.

Three details of the scripts matter for the numbers and are kept here on purpose:

- With dwell knowledge the partial prediction (7) always contains the term of u_{k-N}
  (also when tau = 0), and its end point u_{k-N+n_tau} is counted again in (4)/(12).
- ``U1`` without dwell knowledge keeps that one-term sum with the mode of t = 0;
  ``U2`` without dwell knowledge uses X(t + tau) = X(t).
- The exact predictor's segment sums include both end points, and its gain is the mode one
  step after t + D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

CONTROLLERS = ("U1", "U2", "exact")


@dataclass(frozen=True)
class PublishedRun:
    """Trajectories of one run of the published algorithm.

    Attributes
    ----------
    x : ndarray, shape (K + 1, n)
        States x_0 .. x_K.
    u : ndarray, shape (K, m)
        Controls u_0 .. u_{K-1} computed at t_0 .. t_{K-1}.
    h : float
        Step.
    """

    x: np.ndarray
    u: np.ndarray
    h: float

    def cost(self) -> float:
        """J of eq (141) by the scripts' trapezoid rule.

        Returns
        -------
        float
            ``trapz(t, |x_k|^2) + trapz(t, |u_{k-1}|^2)`` over t_0 .. t_K with u_{-1} = 0
            (the scripts' array offset pairs x_k with the control computed one step earlier).
        """
        shifted = np.vstack([np.zeros((1, self.u.shape[1])), self.u])
        integrand = np.sum(self.x**2, axis=1) + np.sum(shifted**2, axis=1)
        return float(np.trapezoid(integrand, dx=self.h))


class _History:
    """The scripts' control array seen from the controller's sums.

    ``value(j)`` is the control the sums read at formula index j: u_{j - shift} when that
    control exists (0 <= index < k), else 0. ``shift = N_true - N_c`` is the published
    alignment under delay mismatch (0 when the controller's delay is the true one).
    """

    def __init__(self, u: np.ndarray, shift: int):
        self.u, self.shift = u, shift

    def window(self, k: int, first: int, last: int) -> np.ndarray:
        """Controls read for formula indices first..last (inclusive) at step k, shape (L, m)."""
        idx = np.arange(first, last + 1) - self.shift
        out = np.zeros((idx.size, self.u.shape[1]))
        ok = (idx >= 0) & (idx < k)
        out[ok] = self.u[idx[ok]]
        return out


def _power_stack(phi: np.ndarray, count: int) -> np.ndarray:
    """Return phi^0 .. phi^(count-1), shape (count, n, n)."""
    out = np.empty((count,) + phi.shape)
    out[0] = np.eye(phi.shape[0])
    for r in range(1, count):
        out[r] = phi @ out[r - 1]
    return out


def _left_sum(powers: np.ndarray, B: np.ndarray, window: np.ndarray, top: int) -> np.ndarray:
    """sum over the window of powers[top - q] @ B @ window[q] (q = 0 .. L-1)."""
    L = window.shape[0]
    if L == 0:
        return np.zeros(B.shape[0])
    coeff = powers[top - np.arange(L)] @ B  # (L, n, m)
    return np.einsum("lnm,lm->n", coeff, window)


def simulate_published(A, B, K, sigma, *, controller, D, h, T, tau_d, x0,
                       use_dwell_time=True, A_bar=None, B_bar=None, K_bar=None,
                       controller_delay=None) -> PublishedRun:
    """Run the published algorithm for one controller.

    Parameters
    ----------
    A, B, K : array_like, shapes (p, n, n), (p, n, m), (p, m, n)
        Modes of plant (1) and the per-mode gains (u = +K x).
    sigma : array_like of int
        1-based mode at each grid point t_0, t_1, ...; at least K + N + 2 values for the
        exact predictor (the last value is repeated beyond the end, as the scripts do).
    controller : {"U1", "U2", "exact"}
        Average predictor (4)-(7), averaging of predictors (10)-(12) or exact predictor (18).
    D, h, T, tau_d : float
        True delay, step, horizon and minimum dwell time; D/h, T/h and tau_d/h are rounded
        to whole steps as in the scripts.
    x0 : array_like, shape (n,)
        Initial state; the input history is 0.
    use_dwell_time : bool
        False reproduces the ``*_no_dwell_time.m`` scripts.
    A_bar, B_bar, K_bar : array_like, optional
        Average matrices, required for U1.
    controller_delay : float, optional
        D_c assumed by the controller (Section 4.3); defaults to D. The controller's sums use
        the published alignment (controls shifted by the true delay).

    Returns
    -------
    PublishedRun
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller: {controller!r} is not one of {CONTROLLERS}")
    A, B, K = (np.asarray(v, dtype=float) for v in (A, B, K))
    n, m = B.shape[1], B.shape[2]
    steps, N = int(round(T / h)), int(round(D / h))
    Nc = N if controller_delay is None else int(round(controller_delay / h))
    modes = np.asarray(sigma, dtype=int) - 1
    modes = np.concatenate([modes, np.full(steps + N + 2, modes[-1])])
    phis = [expm(a * h) for a in A]
    x = np.zeros((steps + 1, n))
    u = np.zeros((steps, m))
    x[0] = np.asarray(x0, dtype=float)
    history = _History(u, N - Nc)
    law = _law(controller, A, B, K, phis, Nc, h, tau_d, use_dwell_time, A_bar, B_bar, K_bar)
    for k in range(steps):
        u[k] = law(k, x[k], modes, history)
        s = modes[k]
        applied = u[k - N] if k >= N else np.zeros(m)
        x[k + 1] = x[k] + h * (A[s] @ x[k] + B[s] @ applied)
    return PublishedRun(x=x, u=u, h=h)


def _law(controller, A, B, K, phis, Nc, h, tau_d, use_dwell, A_bar, B_bar, K_bar):
    """Return the control law u_k = law(k, x_k, modes, history) of one script."""
    if controller == "exact":
        powers = [_power_stack(phi, Nc + 2) for phi in phis]
        return lambda k, xk, modes, hist: _exact(k, xk, modes, hist, powers, B, K, Nc, h)
    if controller == "U1":
        if A_bar is None or B_bar is None or K_bar is None:
            raise ValueError("U1 needs A_bar, B_bar and K_bar")
        preds = [(np.asarray(K_bar, float), _power_stack(expm(np.asarray(A_bar, float) * h),
                                                          Nc + 2), np.asarray(B_bar, float))]
    else:
        preds = [(K[i], _power_stack(phis[i], Nc + 2), B[i]) for i in range(len(phis))]
    mode_powers = [_power_stack(phi, Nc + 2) for phi in phis]
    dwell_steps = int(round(tau_d / h))
    state = {"switch": 0}

    def law(k, xk, modes, hist):
        if use_dwell and k >= 2 and modes[k] != modes[k - 1]:
            state["switch"] = k
        s0 = state["switch"]
        n_tau = max(0, s0 + dwell_steps - k) if use_dwell else 0
        n_tau = min(n_tau, Nc)
        xt = _partial_prediction(k, xk, n_tau, modes[s0], hist, mode_powers, B, Nc, h,
                                 keep_sum=use_dwell or controller == "U1")
        window = hist.window(k, max(0, k + n_tau - Nc), k)
        total = np.zeros(K.shape[1])
        for gain, powers, b in preds:
            total += gain @ (powers[Nc - n_tau] @ xt + h * _left_sum(powers, b, window,
                                                                     window.shape[0] - 1))
        return total / len(preds)

    return law


def _partial_prediction(k, xk, n_tau, s, hist, mode_powers, B, Nc, h, keep_sum):
    """X(t + tau) of eq (7) as the scripts compute it (see the module notes)."""
    if not keep_sum:
        return xk.copy()
    first = max(0, k - Nc)
    window = hist.window(k, first, k - Nc + n_tau)
    top = k - Nc + n_tau - first
    return mode_powers[s][n_tau] @ xk + h * _left_sum(mode_powers[s], B[s], window, top)


def _exact(k, xk, modes, hist, powers, B, K, N, h):
    """Exact predictor (18) with the scripts' segment sums, gain K_{sigma(t_{k+N+1})}."""
    window = modes[k:k + N + 1]
    starts = [k] + [k + 1 + int(q) for q in np.flatnonzero(np.diff(window))]
    ends = starts[1:] + [k + N]
    seg_modes = [modes[s] for s in starts]
    lengths = [e - s for s, e in zip(starts, ends)]
    prod_x = np.eye(xk.size)
    integral = np.zeros(xk.size)
    for q, (s, e, mq) in enumerate(zip(starts, ends, seg_modes)):
        prod_x = powers[mq][lengths[q]] @ prod_x
        later = np.eye(xk.size)
        for r in range(q + 1, len(starts)):
            later = powers[seg_modes[r]][lengths[r]] @ later
        first = max(0, s - N)
        win = hist.window(k, first, e - N)
        integral += later @ _left_sum(powers[mq], B[mq], win, e - N - first)
    return K[modes[k + N + 1]] @ (prod_x @ xk + h * integral)
