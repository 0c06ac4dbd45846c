"""Slow, independent reference implementations of U1 (4)-(7), U2 (11)-(12) and eq (18).

Written directly from the formulas of ``docs/architecture.md``, separately from
``controllers.predictors``: plain Python loops, one ``scipy.linalg.expm`` per term, Gamma(h)
by numerical quadrature, ``np.linalg.matrix_power`` for the compat powers, and the tau
logic re-derived from the whole sigma sequence. Each function returns (u_k, prediction)
for one step k given everything seen so far, so errors never compound across steps.
"""

from __future__ import annotations

import numpy as np
from numpy.linalg import matrix_power
from scipy.integrate import quad_vec
from scipy.linalg import expm
from scipy.signal import place_poles

_GAMMA_CACHE: dict = {}


def gamma(A, B, h):
    """int_0^h e^{A r} dr B by adaptive quadrature (memoised: it is slow)."""
    key = (A.tobytes(), B.tobytes(), A.shape, B.shape, h)
    if key not in _GAMMA_CACHE:
        _GAMMA_CACHE[key] = quad_vec(lambda r: expm(A * r) @ B, 0.0, h,
                                     epsabs=1e-15, epsrel=1e-14)[0]
    return _GAMMA_CACHE[key]


class Run:
    """What a reference needs: the data seen up to step k and the history convention.

    Parameters
    ----------
    h : float
    N : int
        D_c / h.
    u_history : ndarray (m,)
    shift : int
        N_true - N for history="published", 0 for "own".
    """

    def __init__(self, h, N, u_history, shift=0):
        self.h, self.N, self.u_history, self.shift = h, N, np.asarray(u_history, float), shift
        self.us: list[np.ndarray] = []
        self.sigmas: list[int] = []

    def value(self, j, k):
        """The input the formulas read at formula index j at step k."""
        if j < 0:
            return self.u_history
        jj = j - self.shift
        if jj >= k:
            return np.zeros_like(self.u_history)
        if jj < 0:
            return self.u_history
        return self.us[jj]

    def last_switch(self, k):
        """Index of the last switch <= k in the sigma values seen (0 counts)."""
        k0 = 0
        for i in range(1, k + 1):
            if self.sigmas[i] != self.sigmas[i - 1]:
                k0 = i
        return k0

    def n_tau(self, k, n_d, use_dwell):
        if not use_dwell:
            return 0
        return min(max(0, self.last_switch(k) + n_d - k), self.N)


def dwell_prediction(run, k, x, A, B, nt, s, compat):
    """X(t_k + tau), eq (7), in mode s (0-based)."""
    h, N = run.h, run.N
    if compat:
        Ph = expm(A[s] * h)
        Xt = matrix_power(Ph, nt) @ x
        for j in range(k - N, k - N + nt + 1):
            Xt = Xt + h * matrix_power(Ph, k - N + nt - j) @ B[s] @ run.value(j, k)
        return Xt
    G = gamma(A[s], B[s], h)
    Xt = expm(A[s] * nt * h) @ x
    for j in range(k - N, k - N + nt):
        Xt = Xt + expm(A[s] * (k - N + nt - 1 - j) * h) @ G @ run.value(j, k)
    return Xt


def average_part(run, k, Xt, Ai, Bi, nt, compat):
    """e^{A_i (D_c - tau)} X_t + the sum over [t + tau - D_c, t] of (4)/(12)."""
    h, N = run.h, run.N
    if compat:
        Ph = expm(Ai * h)
        P = matrix_power(Ph, N - nt) @ Xt
        for j in range(k - N + nt, k + 1):
            P = P + h * matrix_power(Ph, k - j) @ Bi @ run.value(j, k)
        return P
    G = gamma(Ai, Bi, h)
    P = expm(Ai * (N - nt) * h) @ Xt
    for j in range(k - N + nt, k):
        P = P + expm(Ai * (k - 1 - j) * h) @ G @ run.value(j, k)
    return P


def u1(run, k, x, A, B, A_bar, B_bar, K_bar, n_d, use_dwell, compat):
    """U1 (4) at step k; returns (u_k, prediction)."""
    nt = run.n_tau(k, n_d, use_dwell)
    # U1_no_dwell_time.m: without dwell knowledge (7) keeps the mode of t0 for ever
    s = run.sigmas[run.last_switch(k) if use_dwell else 0] - 1
    Xt = dwell_prediction(run, k, x, A, B, nt, s, compat)
    P = average_part(run, k, Xt, A_bar, B_bar, nt, compat)
    return K_bar @ P, P


def u2(run, k, x, A, B, K, n_d, use_dwell, compat):
    """U2 (11)-(12) at step k; returns (u_k, (1/p) sum_i P_i)."""
    nt = run.n_tau(k, n_d, use_dwell)
    s = run.sigmas[run.last_switch(k)] - 1
    # U2_no_dwell_time.m: without dwell knowledge X(t + tau) = X(t)
    no_sum = compat and not use_dwell
    Xt = x.copy() if no_sum else dwell_prediction(run, k, x, A, B, nt, s, compat)
    Ps = [average_part(run, k, Xt, A[i], B[i], nt, compat) for i in range(len(A))]
    u = sum(K[i] @ Ps[i] for i in range(len(A))) / len(A)
    return u, sum(Ps) / len(A)


def single_mode(run, k, x, A, B, K, j, compat):
    """Classical predictor feedback of mode j (0-based); returns (u_k, P)."""
    h, N = run.h, run.N
    if compat:
        Ph = expm(A[j] * h)
        P = matrix_power(Ph, N) @ x
        for i in range(k - N, k + 1):
            P = P + h * matrix_power(Ph, k - i) @ B[j] @ run.value(i, k)
        return K[j] @ P, P
    G = gamma(A[j], B[j], h)
    P = expm(A[j] * N * h) @ x
    for i in range(k - N, k):
        P = P + expm(A[j] * (k - 1 - i) * h) @ G @ run.value(i, k)
    return K[j] @ P, P


def exact(run, k, x, A, B, K, mode_at, compat):
    """Exact predictor (18) with the true modes ``mode_at(step)`` (1-based); (u_k, P)."""
    h, N = run.h, run.N
    if not compat:
        P = x
        for s in range(k, k + N):
            i = mode_at(s) - 1
            P = expm(A[i] * h) @ P + gamma(A[i], B[i], h) @ run.value(s - N, k)
        return K[mode_at(k + N) - 1] @ P, P
    bounds = [k] + [q for q in range(k + 1, k + N + 1) if mode_at(q) != mode_at(q - 1)]
    bounds.append(k + N)
    segs = [(a, b, mode_at(a) - 1) for a, b in zip(bounds[:-1], bounds[1:])]
    Ph = [expm(Ai * h) for Ai in A]
    P = np.eye(len(x))
    for a, b, i in segs:
        P = matrix_power(Ph[i], b - a) @ P
    P = P @ x
    for n, (a, b, i) in enumerate(segs):
        later = np.eye(len(x))
        for a2, b2, i2 in segs[n + 1:]:
            later = matrix_power(Ph[i2], b2 - a2) @ later
        inner = np.zeros(len(x))
        for j in range(a - N, b - N + 1):
            inner = inner + matrix_power(Ph[i], b - N - j) @ B[i] @ run.value(j, k)
        P = P + h * later @ inner
    return K[mode_at(k + N + 1) - 1] @ P, P


# -- test systems and signals --------------------------------------------------------

PAPER_A = np.array([[[1, 1], [1, 2]], [[0.97, 1.15], [1.06, 2.09]],
                    [[1.08, 1.2], [1.14, 2.13]]])
PAPER_B = np.array([[[0], [1]], [[0], [1.05]], [[0], [1.1]]])
PAPER_K = np.array([[[-13, -8]], [[-10.7742, -7.6762]], [[-10.5564, -7.4636]]])
PAPER_A_BAR = np.array([[1.0280, 1.1077], [1.0837, 2.0562]])
PAPER_B_BAR = np.array([[0], [1.05]])
PAPER_K_BAR = np.array([[-11.7782, -7.7318]])


class Signal:
    """A minimal stand-in for orchestrator.signals.SwitchingSignal (instants, modes)."""

    def __init__(self, instants, modes):
        self.instants = np.asarray(instants, dtype=float)
        self.modes = np.asarray(modes, dtype=int)


def random_system(rng, p=3, n=3, m=2, scale=0.6):
    """p random modes with gains placing the poles at -1 .. -n (u = +K x)."""
    A = rng.normal(scale=scale, size=(p, n, n))
    B = rng.normal(size=(p, n, m))
    poles = -np.arange(1.0, n + 1.0)
    K = np.stack([-place_poles(A[i], B[i], poles).gain_matrix for i in range(p)])
    return A, B, K


def signal_from_steps(sigma_steps, h):
    """A Signal with an instant at every grid step where the mode changes."""
    sig = np.asarray(sigma_steps)
    idx = np.concatenate([[0], np.flatnonzero(np.diff(sig)) + 1])
    return Signal(idx * h, sig[idx])


def random_modes(rng, p, steps, min_len=1, max_len=12):
    """A random 1-based mode sequence with segment lengths in [min_len, max_len]."""
    out = []
    mode = int(rng.integers(1, p + 1))
    while len(out) < steps:
        out += [mode] * int(rng.integers(min_len, max_len + 1))
        mode = int(rng.choice([q for q in range(1, p + 1) if q != mode])) if p > 1 else mode
    return np.array(out[:steps])
