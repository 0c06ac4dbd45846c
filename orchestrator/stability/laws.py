"""The controllers' coefficient tables, read once, and the per-step law built from them.

This is the ONE module of :mod:`orchestrator.stability` that knows the internals of
:mod:`controllers.predictors`: :func:`law_of` reads the tables a controller built at
construction (one adapter per controller class) into a neutral :class:`LinearLaw` or
:class:`ExactLaw`. Everything else in the package works on those two. A rename inside
``controllers`` is a fix here and nowhere else; the accessor this module would like the
controllers to offer is ``Controller.coefficients()`` returning exactly these fields.

Every law of ``docs/architecture.md`` (exact discretisation) is linear in the measured
state and the stored inputs,

    u_k = G x_k + sum_{l >= 1} a_l u_{k-l},

with "formula" indices j = k - lam of the stored inputs. With ``history="own"`` formula
index j is the controller's own u_j; with ``history="published"`` it is u_{j - shift},
shift = N_true - N (a value not yet computed, output index >= k, reads 0). The lags
returned by :meth:`LinearLaw.step` and :meth:`ExactLaw.step` are output lags
l = lam + shift >= 1.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from swdelay.errors import ConfigurationError

__all__ = ["LinearLaw", "ExactLaw", "law_of", "StepLaw"]


@dataclass(frozen=True)
class StepLaw:
    """The law of one step: u_k = G x_k + sum_l a[l - 1] u_{k-l}, l = 1..len(a).

    Attributes
    ----------
    G : ndarray, shape (m, n)
    a : ndarray, shape (lags, m, m)
        ``a[l - 1]`` multiplies u_{k-l} (output lag l).
    """

    G: np.ndarray
    a: np.ndarray


def _to_output_lags(G, by_formula_lag, shift):
    """Move formula-lag coefficients (lam = 1..N, index lam - 1) to output lags lam + shift."""
    N, m, _ = by_formula_lag.shape
    lags = N + max(shift, 0)
    a = np.zeros((max(lags, 1), m, m))
    lam = np.arange(1, N + 1)
    keep = lam + shift >= 1
    a[lam[keep] + shift - 1] = by_formula_lag[keep]
    return StepLaw(G, a)


@dataclass(frozen=True)
class LinearLaw:
    """U1 (3)-(7) or U2 (10)-(12) in the exact discretisation, as coefficient tables.

    Attributes
    ----------
    name : str
        "U1" or "U2".
    N, shift, n_top : int
        D_c = N h; the history shift; the largest n_tau (min(n_d, N), 0 without dwell).
    n_d : int or None
        tau_d / h (None without dwell-time knowledge).
    M : ndarray, shape (n_top + 1, m, n)
        M(n_tau) = (1/q) sum_i K_i E_i^{N - n_tau} of (4)/(12).
    c : ndarray, shape (N + 1, m, m)
        c(lam) = (1/q) sum_i K_i E_i^{lam - 1} Gamma_i (c(0) = 0).
    E : ndarray, shape (p, n, n)
        E_s = e^{A_s h} of the plant modes (for E_s^{n_tau} in (7)).
    C : ndarray, shape (p, n_top + 1, n, m)
        C_s(r) = E_s^r Gamma_s, the (7) columns.
    """

    name: str
    h: float
    N: int
    shift: int
    n_top: int
    n_d: int | None
    M: np.ndarray
    c: np.ndarray
    E: np.ndarray
    C: np.ndarray

    @property
    def lags(self) -> int:
        """Largest output lag the law reads."""
        return self.N + max(self.shift, 0)

    def step(self, n_tau: int, s: int) -> StepLaw:
        """The law at a step with tau = n_tau h and current mode s (0-based).

        u_k = M(n_tau) [E_s^{n_tau} x_k + sum_{lam=N-n_tau+1}^{N} C_s(lam + n_tau - N - 1)
        u_{k-lam}] + sum_{lam=1}^{N-n_tau} c(lam) u_{k-lam}  (formula lags lam), i.e. (4)
        with (7) (``docs/architecture.md``, exact discretisation).
        """
        N, nt = self.N, int(n_tau)
        if not 0 <= nt <= self.n_top:
            raise ConfigurationError(f"n_tau = {nt} outside 0..{self.n_top}")
        Mt = self.M[nt]
        G = Mt @ np.linalg.matrix_power(self.E[s], nt)
        coef = np.zeros((N,) + self.c.shape[1:])
        coef[:N - nt] = self.c[1:N - nt + 1]
        if nt:
            r = np.arange(nt)                 # lam = N-nt+1..N  ->  r = 0..nt-1
            coef[N - nt:] = np.einsum("mn,rnk->rmk", Mt, self.C[s][r])
        return _to_output_lags(G, coef, self.shift)

    def step_at(self, modes: np.ndarray, k: int) -> StepLaw:
        """The law at step k of a mode sequence (0-based modes per step, t_0 a switch)."""
        s = int(modes[k])
        changes = np.flatnonzero(modes[1:k + 1] != modes[:k])
        k0 = int(changes[-1]) + 1 if changes.size else 0
        return self.step(self.n_tau(k - k0), s)

    def with_dwell(self, n_d: int) -> LinearLaw:
        """The same law with tau_d = n_d h (needs tables up to min(n_d, N))."""
        n_top = min(int(n_d), self.N)
        if n_top > self.n_top:
            raise ConfigurationError(f"tau_d = {n_d} steps needs tables up to n_tau = "
                                     f"{n_top}; this law has {self.n_top}")
        return replace(self, n_d=int(n_d), n_top=n_top, M=self.M[:n_top + 1],
                       C=self.C[:, :n_top + 1])

    def n_tau(self, steps_since_switch: int) -> int:
        """n_tau of (5)-(6) at ``steps_since_switch`` = k - k_0 >= 0."""
        if self.n_d is None:
            return 0
        return min(max(0, self.n_d - int(steps_since_switch)), self.N)


@dataclass(frozen=True)
class ExactLaw:
    """The exact predictor (18) in the exact discretisation, as coefficient tables.

    Attributes
    ----------
    N, shift : int
    K : ndarray, shape (p, m, n)
    E, Gam : ndarrays, shapes (p, n, n), (p, n, m)
        e^{A_i h} and Gamma_i(h).
    """

    name: str
    h: float
    N: int
    shift: int
    K: np.ndarray
    E: np.ndarray
    Gam: np.ndarray
    n_d: None = None

    @property
    def lags(self) -> int:
        """Largest output lag the law reads."""
        return self.N + max(self.shift, 0)

    def step_ahead(self, modes: np.ndarray) -> StepLaw:
        """The law at step k given the true modes sigma_k..sigma_{k+N} (0-based, N + 1).

        P = x(t_k + D_c) by walking the modes, u_k = K_{sigma_{k+N}} P: G =
        K' Phi_{k+N-1} ... Phi_k and the input u^f_{s-N} (formula lag lam = k + N - s)
        gets K' Phi_{k+N-1} ... Phi_{s+1} Gamma_{sigma_s}.
        """
        N = self.N
        modes = np.asarray(modes)
        m, n = self.K.shape[1:]
        row = self.K[modes[N]]
        coef = np.empty((N, m, m))
        for lam in range(1, N + 1):           # s = k + N - lam, from the newest input back
            i = modes[N - lam]
            coef[lam - 1] = row @ self.Gam[i]
            row = row @ self.E[i]
        return _to_output_lags(row, coef, self.shift)

    def step_at(self, modes: np.ndarray, k: int) -> StepLaw:
        """The law at step k of a mode sequence (needs modes up to k + N)."""
        return self.step_ahead(modes[k:k + self.N + 1])

    def step(self, n_tau: int, s: int) -> StepLaw:
        """The law with the mode s (0-based) over the whole horizon (a frozen mode)."""
        return self.step_ahead(np.full(self.N + 1, s))

    def n_tau(self, steps_since_switch: int) -> int:
        """Always 0: the exact predictor has no dwell-time logic."""
        return 0


def _eye_apply(powers, q, n):
    return powers.apply(q, np.eye(n))


def _unflat(flat, count, n_rows, m):
    """Undo ``controllers._tables.flat_reversed``: block b of ``flat`` is X[count-1-b]."""
    X = flat.reshape(n_rows, count, m).transpose(1, 0, 2)[::-1]
    return np.ascontiguousarray(X)


def _linear_law(ctrl) -> LinearLaw:
    d = ctrl.describe()
    N, m, n = ctrl._N, ctrl.n_inputs, ctrl.n_states
    n_d = ctrl._n_d if d.get("use_dwell_time") else None
    n_top = 0 if n_d is None else min(n_d, N)   # as in AveragePredictor._build
    c = _unflat(ctrl._c, N + 1, m, m)
    E = np.stack([_eye_apply(pw, 1, n) for pw in ctrl._seven_powers])
    C = np.stack([_unflat(cols, cols.shape[1] // m, n, m)[:n_top + 1]
                  for cols in ctrl._seven_cols])
    return LinearLaw(name=ctrl.name, h=ctrl.h, N=N, shift=ctrl._hist.shift, n_top=n_top,
                     n_d=n_d, M=np.array(ctrl._M), c=c, E=E, C=C)


def _exact_law(ctrl) -> ExactLaw:
    N, m, n = ctrl._N, ctrl.n_inputs, ctrl.n_states
    E = np.stack([_eye_apply(pw, 1, n) for pw in ctrl._powers])
    Gam = np.stack([_unflat(cols, N + 1, n, m)[0] for cols in ctrl._cols])
    return ExactLaw(name=ctrl.name, h=ctrl.h, N=N, shift=ctrl._hist.shift,
                    K=np.array(ctrl._K), E=E, Gam=Gam)


_ADAPTERS = {"AveragePredictor": _linear_law, "AveragingPredictor": _linear_law,
             "ExactPredictor": _exact_law}


def law_of(controller) -> LinearLaw | ExactLaw:
    """Read a controller's coefficient tables (U1, U2 or exact; exact discretisation).

    Raises
    ------
    ConfigurationError
        For another controller class, the compat discretisation, or tables this adapter
        does not recognise (a changed controller implementation), naming what is missing.
    """
    kind = type(controller).__name__
    adapter = _ADAPTERS.get(kind)
    if adapter is None:
        raise ConfigurationError(f"stability analysis: controller {kind} is not supported; "
                                 f"expected one of {', '.join(_ADAPTERS)}")
    disc = controller.describe().get("discretization")
    if disc != "exact":
        raise ConfigurationError(f"stability analysis: discretization {disc!r} is not "
                                 "supported; the lifted loop is the exact (ZOH) one")
    try:
        return adapter(controller)
    except AttributeError as exc:
        raise ConfigurationError(f"stability analysis: {kind} has no table {exc.name!r}; "
                                 "orchestrator/stability/laws.py must follow the controller "
                                 "implementation") from None
