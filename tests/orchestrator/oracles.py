"""Independent numerical oracles shared by the orchestrator tests (scipy only)."""

import numpy as np
from scipy.linalg import expm


def zoh(a, b, s):
    """e^{a s} and int_0^s e^{a r} dr b, from one exponential of [[a, b], [0, 0]] s."""
    n, m = b.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = a, b
    E = expm(M * s)
    return E[:n, :n], E[:n, n:]
