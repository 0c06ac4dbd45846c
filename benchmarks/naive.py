"""The naive baseline: the published algorithm, recomputing every sum at every step.

The published MATLAB scripts evaluate, at every step k, each predictor sum over the whole
delay window with a fresh matrix power ``Pwr^(i-j)`` per term. This module keeps that
structure -- nothing is cached across steps -- but writes each step in vectorised NumPy:
the power stack ``Phi^0 .. Phi^(L-1)`` of every matrix a step needs is rebuilt by doubling
(batched matmul, ``log2 L`` calls, O(L n^3) flops) and contracted with the window by
``einsum``. That is generous to the baseline (``mpower`` per term costs O(L log L n^3)),
so the speed-ups measured against it are lower bounds.

The formulas and index conventions are those of ``docs/architecture.md`` ("Compat
discretisation") and of :mod:`orchestrator.published`, which precomputes the stacks once;
:func:`simulate_naive` reproduces it to rounding (see ``tests/test_benchmarks_smoke.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

#: Largest power stack held at once, in float64 entries (32 MiB); longer ones are chunked.
CHUNK_ENTRIES = 1 << 22


def power_chunks(phi: np.ndarray, count: int):
    """Yield ``(start, stack)`` with ``stack[r] = phi^(start + r)``, covering 0 .. count-1.

    The first chunk is built by doubling (``stack[c:2c] = stack[:c] @ phi^c``); each later
    chunk is the first one times ``phi^start``. Nothing is reused between calls.

    Parameters
    ----------
    phi : ndarray, shape (n, n)
    count : int
        Number of powers, >= 1.

    Yields
    ------
    start : int
    stack : ndarray, shape (c, n, n)
    """
    n = phi.shape[0]
    size = max(1, min(count, CHUNK_ENTRIES // (n * n)))
    base = np.empty((size, n, n))
    base[0] = np.eye(n)
    filled, top = 1, phi
    while filled < size:
        c = min(filled, size - filled)
        base[filled:filled + c] = base[:c] @ top
        filled += c
        top = base[filled - 1] @ phi
    stride = base[-1] @ phi
    offset = np.eye(n)
    for start in range(0, count, size):
        c = min(size, count - start)
        yield start, base[:c] if start == 0 else base[:c] @ offset
        offset = offset @ stride


def power_sum(phi: np.ndarray, b: np.ndarray, window: np.ndarray, exponent: int):
    """Return ``(phi^exponent, sum_q phi^(L-1-q) b window[q])`` from a fresh power stack.

    Parameters
    ----------
    phi : ndarray, shape (n, n)
    b : ndarray, shape (n, m)
    window : ndarray, shape (L, m)
        Controls, oldest first; the newest is weighted by ``phi^0``.
    exponent : int
        The power of ``phi`` also wanted (the state term), >= 0.

    Returns
    -------
    power : ndarray, shape (n, n)
    total : ndarray, shape (n,)
    """
    L = window.shape[0]
    weighted = window[::-1] @ b.T  # row r multiplies phi^r
    total = np.zeros(phi.shape[0])
    power = None
    for start, stack in power_chunks(phi, max(L, exponent + 1)):
        stop = min(start + stack.shape[0], L)
        if stop > start:
            total += np.einsum("rij,rj->i", stack[:stop - start], weighted[start:stop])
        if start <= exponent < start + stack.shape[0]:
            power = stack[exponent - start].copy()
    return power, total


def literal_power_sum(phi: np.ndarray, b: np.ndarray, window: np.ndarray, exponent: int):
    """:func:`power_sum` term by term, one ``matrix_power`` per term, as the scripts do.

    ``Pwr^(i-j)`` for every term of every sum at every step (MATLAB's ``mpower``, i.e.
    repeated squaring): O(L n^3 log L) flops and one Python iteration per term. Only the
    reference row "literal" of the table uses it.
    """
    L = window.shape[0]
    total = np.zeros(phi.shape[0])
    for q in range(L):
        total += np.linalg.matrix_power(phi, L - 1 - q) @ (b @ window[q])
    return np.linalg.matrix_power(phi, exponent), total


@dataclass(frozen=True)
class NaiveSetup:
    """Data of one naive controller: modes, gains, grid counts (compat discretisation).

    Attributes
    ----------
    A, B, K : ndarray, shapes (p, n, n), (p, n, m), (p, m, n)
    phis : ndarray, shape (p, n, n)
        ``expm(A_i h)``.
    pred : tuple of (K, Phi, B) triples
        The predictors averaged: one (K_bar, Phi_bar, B_bar) for U1, one per mode for U2.
    N, dwell_steps : int
        Controller delay and dwell time in steps.
    h : float
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    phis: np.ndarray
    pred: tuple
    N: int
    dwell_steps: int
    h: float


class NaiveController:
    """The published U1, U2 or exact predictor, every sum recomputed at every step.

    Parameters
    ----------
    A, B, K : array_like, shapes (p, n, n), (p, n, m), (p, m, n)
    modes : array_like of int
        1-based mode at every grid point the run touches (at least ``steps + N + 2``).
    controller : {"U1", "U2", "exact"}
    N : int
        D_c / h.
    h : float
    dwell_steps : int
        tau_d / h.
    steps : int
        Length of the control array kept (the scripts keep the whole run).
    A_bar, B_bar, K_bar : array_like, optional
        Average matrices, required for U1.
    literal : bool
        Evaluate each sum term by term with :func:`literal_power_sum` (the scripts' own
        loop) instead of the vectorised :func:`power_sum`.
    """

    def __init__(self, A, B, K, modes, *, controller, N, h, dwell_steps, steps,
                 A_bar=None, B_bar=None, K_bar=None, literal=False):
        A, B, K = (np.asarray(v, dtype=float) for v in (A, B, K))
        phis = np.stack([expm(a * h) for a in A])
        if controller == "U1":
            pred = ((np.asarray(K_bar, float), expm(np.asarray(A_bar, float) * h),
                     np.asarray(B_bar, float)),)
        else:
            pred = tuple(zip(K, phis, B))
        self.setup = NaiveSetup(A, B, K, phis, pred, int(N), int(dwell_steps), float(h))
        self.controller = controller
        modes = np.asarray(modes, dtype=int) - 1
        self.modes = np.concatenate([modes, np.full(steps + N + 2, modes[-1])])
        self.u = np.zeros((steps, B.shape[2]))
        self.switch = 0
        self.power_sum = literal_power_sum if literal else power_sum

    def fill_history(self, k: int, rng) -> None:
        """Give u_0 .. u_{k-1} random values, so a step at k >= N sees a full window."""
        self.u[:k] = rng.standard_normal((k, self.u.shape[1]))
        changes = np.flatnonzero(np.diff(self.modes[:k + 1])) + 1
        self.switch = int(changes[-1]) if changes.size else 0

    def window(self, k: int, first: int, last: int) -> np.ndarray:
        """Controls u_first .. u_last as the sums read them at step k (0 outside 0 .. k-1)."""
        out = np.zeros((max(0, last - first + 1), self.u.shape[1]))
        lo, hi = max(first, 0), min(last, k - 1)
        if hi >= lo:
            out[lo - first:hi - first + 1] = self.u[lo:hi + 1]
        return out

    def step(self, k: int, x: np.ndarray) -> np.ndarray:
        """Return u_k for the state x_k and store it in the history."""
        if self.controller == "exact":
            u = self._exact(k, x)
        else:
            u = self._average(k, x)
        self.u[k] = u
        return u

    def _average(self, k: int, x: np.ndarray) -> np.ndarray:
        """U1 (4)-(7) or U2 (10)-(12) with dwell knowledge, as the scripts compute them."""
        st, modes = self.setup, self.modes
        if k >= 2 and modes[k] != modes[k - 1]:
            self.switch = k
        n_tau = min(max(0, self.switch + st.dwell_steps - k), st.N)
        s = modes[self.switch]
        first = max(0, k - st.N)
        window = self.window(k, first, k - st.N + n_tau)
        power, partial = self.power_sum(st.phis[s], st.B[s], window, n_tau)
        xt = power @ x + st.h * partial
        window = self.window(k, max(0, k + n_tau - st.N), k)
        total = np.zeros(st.K.shape[1])
        for gain, phi, b in st.pred:
            power, tail = self.power_sum(phi, b, window, st.N - n_tau)
            total += gain @ (power @ xt + st.h * tail)
        return total / len(st.pred)

    def _exact(self, k: int, x: np.ndarray) -> np.ndarray:
        """Exact predictor (18) with the scripts' segment sums, gain K_{sigma(t_{k+N+1})}."""
        st, N = self.setup, self.setup.N
        seg = self.modes[k:k + N + 1]
        starts = [k] + [k + 1 + int(q) for q in np.flatnonzero(np.diff(seg))]
        ends = starts[1:] + [k + N]
        parts = []
        for s, e in zip(starts, ends):
            mq = self.modes[s]
            first = max(0, s - N)
            power, total = self.power_sum(st.phis[mq], st.B[mq], self.window(k, first, e - N),
                                     e - s)
            parts.append((power, total))
        prediction = x.copy()
        for power, _ in parts:
            prediction = power @ prediction
        for q, (_, total) in enumerate(parts):
            later = total
            for power, _ in parts[q + 1:]:
                later = power @ later
            prediction = prediction + st.h * later
        return st.K[self.modes[k + N + 1]] @ prediction


@dataclass(frozen=True)
class NaiveRun:
    """States x_0 .. x_K and controls u_0 .. u_{K-1} of :func:`simulate_naive`."""

    x: np.ndarray
    u: np.ndarray


def euler_step(ctrl: NaiveController, k: int, x: np.ndarray) -> np.ndarray:
    """The scripts' plant: x_{k+1} = x_k + h (A_s x_k + B_s u_{k-N}), u_j = 0 for j < 0."""
    st = ctrl.setup
    s = ctrl.modes[k]
    applied = ctrl.u[k - st.N] if k >= st.N else np.zeros(ctrl.u.shape[1])
    return x + st.h * (st.A[s] @ x + st.B[s] @ applied)


def simulate_naive(A, B, K, sigma, *, controller, N, h, steps, dwell_steps, x0,
                   A_bar=None, B_bar=None, K_bar=None) -> NaiveRun:
    """Run the published algorithm (dwell knowledge, D_c = D) the naive way.

    Parameters
    ----------
    A, B, K : array_like
        Modes and gains, as for :class:`NaiveController`.
    sigma : array_like of int
        1-based mode at each grid point.
    controller : {"U1", "U2", "exact"}
    N, steps, dwell_steps : int
        D/h, T/h and tau_d/h.
    h : float
    x0 : array_like, shape (n,)
    A_bar, B_bar, K_bar : array_like, optional
        Required for U1.

    Returns
    -------
    NaiveRun
    """
    ctrl = NaiveController(A, B, K, sigma, controller=controller, N=N, h=h,
                           dwell_steps=dwell_steps, steps=steps, A_bar=A_bar, B_bar=B_bar,
                           K_bar=K_bar)
    x = np.zeros((steps + 1, len(x0)))
    x[0] = x0
    for k in range(steps):
        ctrl.step(k, x[k])
        x[k + 1] = euler_step(ctrl, k, x[k])
    return NaiveRun(x=x, u=ctrl.u)
