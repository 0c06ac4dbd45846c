"""The one home of the controllers' checks: gains, PBH, Hurwitz, options, number text.

Each helper records its findings in a :class:`swdelay.validation.Problems` collector
so a constructor can report every mistake at once. Modes are 1-based in messages.
"""

from __future__ import annotations

import math

import numpy as np

from swdelay.constants import DISCRETIZATIONS, HISTORIES  # noqa: F401 (re-exported)
from swdelay.validation import Problems, check_modes

#: Relative rank tolerance of the PBH test (times |[A, B]|_2), see :func:`pbh_failures`.
PBH_RTOL = math.sqrt(np.finfo(float).eps)


def modes(A, B) -> tuple[np.ndarray, np.ndarray]:
    """Validate and stack the mode matrices (delegates to :func:`check_modes`)."""
    return check_modes(A, B)


def gains(problems: Problems, K, p: int, m: int, n: int, name: str = "K"):
    """Return K of shape (p, m, n) or None after recording the problems.

    Also used by :mod:`controllers.design` (which first wraps a single gain in a list).
    """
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


def pbh_failures(A: np.ndarray, B: np.ndarray, *, only_unstable: bool) -> list[complex]:
    """Eigenvalues of A that fail the PBH rank test rank [A - lambda I, B] = n.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    only_unstable : bool
        True tests only eigenvalues with Re >= 0 (stabilizability); False tests all of
        them (controllability).

    Returns
    -------
    list of complex
        The failing eigenvalues; empty when the pair passes.

    Notes
    -----
    The rank is decided on the smallest singular value against ``PBH_RTOL |[A, B]|_2``.
    Relative to the norm, so the verdict does not depend on the model's units; sqrt(eps)
    rather than a few eps because the test is evaluated at *computed* eigenvalues, which
    for a defective eigenvalue are only sqrt(eps)-accurate: an uncontrollable Jordan pair
    in a random basis gives smallest singular values up to about 5e-9 |[A, B]|_2
    (``tests/controllers/test_checks.py``).
    """
    n = A.shape[0]
    tol = PBH_RTOL * float(np.linalg.norm(np.hstack([A, B]), 2))
    failures = []
    for lam in np.linalg.eigvals(A):
        if only_unstable and lam.real < 0:
            continue
        sv = np.linalg.svd(np.hstack([A - lam * np.eye(n), B.astype(complex)]),
                           compute_uv=False)
        if sv[n - 1] <= tol:
            failures.append(complex(lam))
    return failures


def pbh(problems: Problems, A: np.ndarray, B: np.ndarray, *, only_unstable: bool = True
        ) -> None:
    """Record every mode whose pair (A_i, B_i) fails the PBH test (:func:`pbh_failures`).

    ``only_unstable=True`` checks stabilizability, False controllability.
    """
    what = "stabilizable" if only_unstable else "controllable"
    for i in range(A.shape[0]):
        bad = pbh_failures(A[i], B[i], only_unstable=only_unstable)
        if bad:
            lams = f"eigenvalues {plain_numbers(bad)} are" if len(bad) > 1 else \
                f"eigenvalue {plain(bad[0])} is"
            problems.add(f"mode {i + 1}: (A[{i + 1}], B[{i + 1}]) is not {what}: {lams} "
                         "uncontrollable (PBH rank test)")


def hurwitz(problems: Problems, M: np.ndarray, label: str, hint: str = "") -> None:
    """Record a problem naming ``label`` and its rightmost eigenvalue unless M is Hurwitz."""
    eig = np.linalg.eigvals(M)
    lam = eig[np.argmax(eig.real)]
    if not lam.real < 0:
        problems.add(f"{label} is not Hurwitz: eigenvalue {plain(lam)} has real part >= 0"
                     f"{hint}")


def mode_gains(problems: Problems, A, B, K, hint: str = "") -> None:
    """Stabilizability of every (A_i, B_i) and Hurwitz A_i + B_i K_i (K may be None)."""
    pbh(problems, A, B, only_unstable=True)
    closed_loops(problems, A, B, K, hint)


def closed_loops(problems: Problems, A, B, K, hint: str = "") -> None:
    """Record every mode whose closed loop A_i + B_i K_i is not Hurwitz (K may be None)."""
    if K is None:
        return
    for i in range(A.shape[0]):
        hurwitz(problems, A[i] + B[i] @ K[i],
                f"mode {i + 1}: A[{i + 1}] + B[{i + 1}] K[{i + 1}]", hint)


def plain(x) -> str:
    """A number as text without NumPy's repr: ``-2``, ``1.5e-09``, ``-1+2j``."""
    z = complex(x)
    if abs(z.imag) <= 1e-12 * max(1.0, abs(z.real)):
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}j"


def shown(value) -> str:
    """``repr(value)`` with NumPy scalars as Python ones (``1.5``, not ``np.float64(1.5)``)."""
    return repr(value.item() if isinstance(value, np.generic) else value)


def plain_numbers(values) -> str:
    """Numbers as comma-separated :func:`plain` text."""
    return ", ".join(plain(v) for v in np.ravel(values))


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


def common_options(problems: Problems, h, delay, tau_d, use_dwell_time, discretization,
                   history_, true_delay):
    """Check the options every predictor shares; return (h, N, n_d, history shift).

    N = D_c / h, n_d = tau_d / h (None when neither tau_d nor dwell knowledge is given),
    the shift as :func:`history`; any of them None after recording a problem.
    """
    h = problems.positive(h, "h")
    N = steps(problems, delay, h, "delay")
    n_d = None
    if tau_d is not None or use_dwell_time:
        n_d = steps(problems, tau_d, h, "tau_d")
    choice(problems, discretization, "discretization", DISCRETIZATIONS)
    shift = history(problems, history_, true_delay, h, N)
    return h, N, n_d, shift
