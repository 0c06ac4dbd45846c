"""The lifted closed loop z_k = (x_k, u_{k-1}, ..., u_{k-L}): one step as a sparse matrix.

Plant (1) in the exact (ZOH) discretisation with a true delay D = (N_p + theta) h,
0 <= theta < 1, which may differ from the controller's D_c = N h: on [t_k, t_{k+1}) the
plant sees u_{k-N_p-1} for theta h and u_{k-N_p} for the rest of the step, so

    x_{k+1} = Phi_s x_k + Gamma_s((1-theta) h) u_{k-N_p}
              + e^{A_s (1-theta) h} Gamma_s(theta h) u_{k-N_p-1}

(``fmus/plant/readme.md``; theta = 0 for D a multiple of h). The controller's step law
u_k = G x_k + sum_l a_l u_{k-l} (:mod:`orchestrator.stability.laws`) closes the loop:

    z_{k+1} = T_k z_k,   T_k = [[Phi_s + (Gb G if N_p = 0), ...], [G, a_1 .. a_L], shift],

a companion-like shift register with n^2 + L m^2 + (L - 1) m + O(n m) nonzeros.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from orchestrator.stability.laws import StepLaw
from swdelay.errors import ConfigurationError
from swdelay.linalg import zoh

__all__ = ["LiftedPlant", "LiftedLoop"]


@dataclass(frozen=True)
class LiftedPlant:
    """The plant's modes over one step h with the true delay D, exact discretisation.

    Attributes
    ----------
    Phi : ndarray, shape (p, n, n)
    G_new, G_old : ndarrays, shape (p, n, m)
        Coefficients of u_{k-N_p} and u_{k-N_p-1} in x_{k+1}.
    N_p : int
    theta : float
    """

    h: float
    D: float
    N_p: int
    theta: float
    Phi: np.ndarray
    G_new: np.ndarray
    G_old: np.ndarray

    @classmethod
    def from_modes(cls, A, B, D: float, h: float) -> LiftedPlant:
        """Discretise (A_i, B_i) over h with the delay D >= 0 (any real D, exact ZOH)."""
        A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
        if not (math.isfinite(D) and D >= 0):
            raise ConfigurationError(f"plant delay D = {D!r}: expected a finite number >= 0")
        steps = D / h
        N_p = int(math.floor(steps + 1e-9))
        theta = steps - N_p
        if abs(theta) < 1e-9:
            theta = 0.0
        Phi, G_new, G_old = [], [], []
        for A_i, B_i in zip(A, B):
            E, Gam = zoh(A_i, B_i, h)
            Phi.append(E)
            if theta == 0.0:
                G_new.append(Gam)
                G_old.append(np.zeros_like(Gam))
            else:
                E1, G1 = zoh(A_i, B_i, (1.0 - theta) * h)
                _, Gth = zoh(A_i, B_i, theta * h)
                G_new.append(G1)
                G_old.append(E1 @ Gth)
        return cls(h=float(h), D=float(D), N_p=N_p, theta=float(theta), Phi=np.stack(Phi),
                   G_new=np.stack(G_new), G_old=np.stack(G_old))

    @property
    def lags(self) -> int:
        """Largest input lag the plant reads."""
        return self.N_p + (1 if self.theta else 0)


class LiftedLoop:
    """One plant and one controller law on the lifted state z = (x, u_{k-1}, .., u_{k-L}).

    Parameters
    ----------
    plant : LiftedPlant
    lags : int
        The largest lag the controller law reads (``law.lags``); L = max(lags, plant lags, 1).
    """

    def __init__(self, plant: LiftedPlant, lags: int):
        self.plant = plant
        self.n = plant.Phi.shape[1]
        self.m = plant.G_new.shape[2]
        self.L = max(int(lags), plant.lags, 1)
        self.dim = self.n + self.L * self.m

    def state(self, x, past_inputs) -> np.ndarray:
        """z from x_k and the inputs u_{k-1}, u_{k-2}, ... (newest first, at least L)."""
        past = np.asarray(past_inputs, dtype=float).reshape(-1, self.m)[:self.L]
        if len(past) < self.L:
            raise ConfigurationError(f"past_inputs: {len(past)} given; the lifted state "
                                     f"needs L = {self.L}")
        return np.concatenate([np.asarray(x, dtype=float), past.reshape(-1)])

    def matrix(self, law: StepLaw, mode: int) -> sp.csr_matrix:
        """T_k for the step law ``law`` and plant mode ``mode`` (0-based), CSR (dim, dim)."""
        n, m, L = self.n, self.m, self.L
        pl = self.plant
        lags = law.a.shape[0]
        if lags > L:
            raise ConfigurationError(f"law reads lag {lags} > L = {L}")
        u_row = np.zeros((m, self.dim))
        u_row[:, :n] = law.G
        u_row[:, n:n + lags * m] = law.a.transpose(1, 0, 2).reshape(m, lags * m)
        x_row = np.zeros((n, self.dim))
        x_row[:, :n] = pl.Phi[mode]
        for coef, lag in ((pl.G_new[mode], pl.N_p), (pl.G_old[mode], pl.N_p + 1)):
            if lag == 0:
                x_row += coef @ u_row
            elif lag <= L and np.any(coef):
                x_row[:, n + (lag - 1) * m:n + lag * m] += coef
        top = sp.csr_matrix(np.vstack([x_row, u_row]))
        if L == 1:
            return top
        shift = sp.hstack([sp.csr_matrix((m * (L - 1), n)), sp.identity(m * (L - 1)),
                           sp.csr_matrix((m * (L - 1), m))])
        return sp.vstack([top, shift]).tocsr()
