"""Linear algebra shared by the plant, the controllers and the results."""

from __future__ import annotations

import numpy as np


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Return ``Phi(h) = e^{A h}`` and ``Gamma(h) = int_0^h e^{A r} dr B``.

    Both come from one exponential of the augmented matrix ``[[A, B], [0, 0]] h``: the
    exact zero-order-hold discretisation of dX/dt = A X + B u over one step h.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    h : float
        Step length.

    Returns
    -------
    Phi : ndarray, shape (n, n)
    Gamma : ndarray, shape (n, m)
    """
    # imported here: scipy takes ~0.3 s, which commands that build no controller skip
    from scipy.linalg import expm

    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A
    aug[:n, n:] = B
    ex = expm(aug * h)
    return ex[:n, :n].copy(), ex[:n, n:].copy()
