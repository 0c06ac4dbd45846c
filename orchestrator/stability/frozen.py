"""Frozen modes: the lifted loop with one mode for ever, its spectral radius and margins.

A mode s "frozen" after its dwell window (n_tau = 0) gives the LTI lifted loop
z_{k+1} = F_s z_k (:mod:`orchestrator.stability.lifted`); it is stable exactly when the
spectral radius rho(F_s) < 1, with continuous growth rate ln(rho) / h. rho is found on
F_s^q (q steps ~ 1 s) by ARPACK (``scipy.sparse.linalg.eigs``) applied through sparse
matrix-vector products: the eigenvalues of F_s cluster near the unit circle (|lambda| =
e^{Re(s) h}), those of F_s^q do not. Small loops use dense eigenvalues.

The delay-mismatch margin is the interval of true delays D around D_c where rho < 1,
found by a doubling scan outward from D_c followed by bisection on rho = 1. With
``history="own"`` the true delay is any real D (fractional delays in the plant); with
``history="published"`` the alignment needs N_true = D / h whole steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse.linalg as sla

from orchestrator.stability.lifted import LiftedLoop, LiftedPlant

__all__ = ["FrozenMode", "spectral_radius", "frozen_matrix", "frozen_mode", "delay_margins",
           "DENSE_BELOW"]

#: Loops with fewer lifted states than this use dense eigenvalues.
DENSE_BELOW = 400


@dataclass(frozen=True)
class FrozenMode:
    """rho, the dominant eigenvalue and the rate ln(rho)/h of one frozen mode."""

    rho: float
    eigenvalue: complex
    rate: float


def _power_operator(T, q):
    def apply(v):
        for _ in range(q):
            v = T @ v
        return v
    return sla.LinearOperator(T.shape, matvec=apply, matmat=apply, dtype=float)


def spectral_radius(T, h: float, horizon: float = 1.0) -> tuple[float, complex]:
    """rho(T) and a dominant eigenvalue of the sparse step matrix T of step h.

    Dense eigenvalues below :data:`DENSE_BELOW` states; otherwise ARPACK's largest-
    magnitude eigenvalues of T^q with q = horizon / h steps, rho = |mu|^{1/q}.
    """
    if T.shape[0] < DENSE_BELOW:
        ev = np.linalg.eigvals(T.toarray())
        i = int(np.argmax(np.abs(ev)))
        return float(abs(ev[i])), complex(ev[i])
    q = max(1, int(round(horizon / h)))
    try:
        mu = sla.eigs(_power_operator(T, q), k=3, which="LM", tol=1e-11, ncv=24,
                      return_eigenvectors=False, maxiter=60)
    except sla.ArpackNoConvergence:
        # rare near-ties in |mu|: dense eigenvalues are slower but always answer
        ev = np.linalg.eigvals(T.toarray())
        i = int(np.argmax(np.abs(ev)))
        return float(abs(ev[i])), complex(ev[i])
    top = mu[int(np.argmax(np.abs(mu)))]
    rho = float(abs(top)) ** (1.0 / q)
    lam = rho * np.exp(1j * np.angle(top) / q)   # one q-th root; the modulus is what counts
    return rho, complex(lam)


def frozen_matrix(law, plant: LiftedPlant, mode: int):
    """F_s: the lifted step with n_tau = 0 in mode ``mode`` (0-based), sparse."""
    loop = LiftedLoop(plant, law.lags)
    return loop.matrix(law.step(0, mode), mode)


def frozen_mode(law, plant: LiftedPlant, mode: int) -> FrozenMode:
    """Spectral radius and growth rate of the frozen mode ``mode`` (0-based)."""
    rho, lam = spectral_radius(frozen_matrix(law, plant, mode), plant.h)
    return FrozenMode(rho=rho, eigenvalue=lam, rate=math.log(rho) / plant.h)


def _published(law, N_true: int):
    return replace(law, shift=N_true - law.N)


def delay_margins(law, A, B, mode: int, history: str, *, cap: float = 0.2,
                  tol: float = 1e-3, first: float = 1e-3) -> tuple[float | None, float | None]:
    """Margins (low, high) in percent of D_c of the frozen mode ``mode`` (0-based).

    Parameters
    ----------
    law : LinearLaw or ExactLaw
        The controller's law (its own shift is ignored: ``history`` decides).
    A, B : ndarray
        The plant's modes.
    history : {"own", "published"}
    cap : float
        The scan stops at D = (1 +- cap) D_c; a margin equal to 100 cap means ">= cap".
    tol : float
        Bisection resolution in D / D_c (``"published"``: one step, h / D_c, at least).
    first : float
        First relative offset of the doubling scan.

    Returns
    -------
    (low, high) : percent, or (None, None) when the mode is unstable at D = D_c.
    """
    h, N = law.h, law.N

    def stable(ratio):
        D = ratio * N * h
        if history == "published":
            n_true = int(round(ratio * N))
            lw, D = _published(law, n_true), n_true * h
        else:
            lw = replace(law, shift=0)
        plant = LiftedPlant.from_modes(A, B, D, h)
        rho, _ = spectral_radius(frozen_matrix(lw, plant, mode), h)
        return rho < 1.0

    if not stable(1.0):
        return None, None
    # offsets in units of `unit` (one step for "published", tol for "own")
    unit = 1.0 / N if history == "published" else tol
    top = max(1, int(math.floor(cap / unit + 1e-9)))
    offs, o = [], max(1, int(round(first / unit)))
    while o < top:
        offs.append(o)
        o *= 2
    offs.append(top)
    out = []
    for direction in (-1, 1):
        good, bad = 0, None
        for o in offs:
            if stable(1.0 + direction * o * unit):
                good = o
            else:
                bad = o
                break
        while bad is not None and bad - good > 1:
            mid = (good + bad) // 2
            if stable(1.0 + direction * mid * unit):
                good = mid
            else:
                bad = mid
        out.append(100.0 * good * unit)
    return out[0], out[1]
