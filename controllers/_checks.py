"""Validation shared by the controllers: gains, stabilizability, Hurwitz, options.

Each helper records its findings in a :class:`swdelay.validation.Problems` collector
so a constructor can report every mistake at once. Modes are 1-based in messages.
"""

from __future__ import annotations

import numpy as np

from swdelay.constants import DISCRETIZATIONS, HISTORIES  # noqa: F401 (re-exported)
from swdelay.validation import Problems, check_modes


def modes(A, B) -> tuple[np.ndarray, np.ndarray]:
    """Validate and stack the mode matrices (delegates to :func:`check_modes`)."""
    return check_modes(A, B)


def gains(problems: Problems, K, p: int, m: int, n: int, name: str = "K"):
    """Return K of shape (p, m, n) or None after recording the problems."""
    try:
        K_list = list(K)
    except TypeError:
        problems.add(f"{name}: expected {p} gain matrices of shape ({m}, {n}), got {K!r}",
                     dimension=True)
        return None
    if len(K_list) != p:
        problems.add(f"{name}: {len(K_list)} gain matrices for {p} modes", dimension=True)
        return None
    Ks = [problems.array(k, f"{name}[{i + 1}]", 2, (m, n)) for i, k in enumerate(K_list)]
    if any(k is None for k in Ks):
        return None
    return np.stack(Ks)


def stabilizable(problems: Problems, A: np.ndarray, B: np.ndarray, label: str) -> None:
    """PBH test: every eigenvalue with Re >= 0 must satisfy rank [A - lambda I, B] = n.

    The rank decision uses the smallest singular value against ``1e-10 |[A, B]|_2``, so
    it does not depend on the units of the model.
    """
    n = A.shape[0]
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    for lam in np.linalg.eigvals(A):
        if lam.real < 0:
            continue
        M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        smin = np.linalg.svd(M, compute_uv=False)[-1]
        if smin <= 1e-10 * scale:
            problems.add(f"{label} is not stabilizable: eigenvalue {_fmt(lam)} is "
                         f"uncontrollable (PBH: smallest singular value of "
                         f"[A - lambda I, B] is {smin:.3g})")


def hurwitz(problems: Problems, M: np.ndarray, label: str) -> None:
    """Record a problem naming ``label`` and the first eigenvalue with Re >= 0."""
    eig = np.linalg.eigvals(M)
    bad = eig[eig.real >= 0]
    if bad.size:
        lam = bad[np.argmax(bad.real)]
        problems.add(f"{label} is not Hurwitz: eigenvalue {_fmt(lam)} has real part >= 0")


def mode_gains(problems: Problems, A, B, K) -> None:
    """Stabilizability of every (A_i, B_i) and Hurwitz A_i + B_i K_i (K may be None)."""
    for i in range(A.shape[0]):
        stabilizable(problems, A[i], B[i], f"mode {i + 1}: (A[{i + 1}], B[{i + 1}])")
        if K is not None:
            hurwitz(problems, A[i] + B[i] @ K[i],
                    f"mode {i + 1}: A[{i + 1}] + B[{i + 1}] K[{i + 1}]")


def choice(problems: Problems, value, name: str, allowed: tuple[str, ...]):
    """Return ``value`` if it is one of ``allowed``; else record a problem and return None."""
    if value not in allowed:
        problems.add(f"{name}: {value!r} is not one of {', '.join(map(repr, allowed))}")
        return None
    return value


def steps(problems: Problems, value, h, name: str):
    """Return ``value / h`` as an int >= 1 (value > 0, a multiple of h) or None."""
    x = problems.positive(value, name)
    if x is None or h is None:
        return None
    return problems.multiple_of(x, h, name)


def history(problems: Problems, history_, true_delay, h, N):
    """Return the shift ``N_true - N`` of ``history="published"`` (0 for "own") or None."""
    kind = choice(problems, history_, "history", HISTORIES)
    if kind != "published":
        return 0
    if true_delay is None:
        problems.add("history='published' needs true_delay= (the plant's delay D); it "
                     "reproduces the published scripts' alignment and is not implementable")
        return None
    N_true = steps(problems, true_delay, h, "true_delay")
    if N_true is None or N is None:
        return None
    return N_true - N


def _fmt(lam: complex) -> str:
    if abs(lam.imag) <= 1e-12 * max(1.0, abs(lam.real)):
        return f"{lam.real:.6g}"
    return f"{lam.real:.6g}{lam.imag:+.6g}j"
