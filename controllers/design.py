"""Design tools: mode gains, average matrices (8)-(9) and Lyapunov matrices (13).

Sign convention: u = +K x, so the closed loop of mode i is A_i + B_i K_i. scipy's
``place_poles`` and ``solve_continuous_are`` give gains for u = -K x; the functions here
negate them.

Every function accepts the modes stacked, ``A`` of shape (p, n, n), ``B`` (p, n, m),
``K`` (p, m, n), and the pole-placement and LQR helpers also accept a single pair
``A`` (n, n), ``B`` (n, m), returning a single gain (m, n). Modes are 1-based in messages.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from controllers import _checks
from controllers._checks import PBH_RTOL, pbh_failures  # noqa: F401 (public here)
from swdelay.constants import NORMS
from swdelay.errors import ConfigurationError, DimensionError, SolverError
from swdelay.validation import Problems, check_modes

__all__ = [
    "SolverError",
    "average_matrices",
    "check_hurwitz",
    "elementwise_mean",
    "lqr_gains",
    "lyapunov_matrices",
    "pbh_failures",
    "place_gains",
]

#: Relative tolerance on symmetry of Q, R and on the Lyapunov residual.
SYMMETRY_RTOL = 1e-10
LYAPUNOV_RTOL = 1e-9

if TYPE_CHECKING:
    import cvxpy as cp


def _cvxpy():
    """cvxpy, imported only when a convex averaging (8)-(9) is solved (it takes seconds)."""
    import cvxpy

    return cvxpy


# ----------------------------------------------------------------------------- helpers


def _stacked_pair(A, B) -> tuple[np.ndarray, np.ndarray, bool]:
    """Return (A, B) stacked as (p, n, n), (p, n, m) and whether a single pair was given."""
    single = np.ndim(A) == 2
    if single:
        if np.ndim(B) == 1:
            B = np.reshape(B, (-1, 1))
        A, B = [A], [B]
    As, Bs = check_modes(A, B)
    return As, Bs, single


def _stacked_gains(K, p: int, m: int, n: int, single: bool) -> np.ndarray:
    """Validate K as (p, m, n) (or (m, n) for a single pair)."""
    problems = Problems()
    if single and np.ndim(K) == 2:
        K = [K]
    Ks = _checks.gains(problems, K, p, m, n)
    problems.raise_if_any()
    return Ks


def _stacked_square(M, p: int, size: int, name: str) -> np.ndarray:
    """Validate a weight given once (size, size) or per mode (p, size, size)."""
    problems = Problems()
    if np.ndim(M) == 2:
        M = [M] * p
    M = list(M)
    if len(M) != p:
        problems.add(f"{name}: {len(M)} matrices for {p} modes", dimension=True)
        problems.raise_if_any()
    Ms = [problems.array(q, f"{name}[{i + 1}]", 2, (size, size)) for i, q in enumerate(M)]
    problems.raise_if_any()
    return np.stack(Ms)


def _check_symmetric(M: np.ndarray, name: str, *, definite: bool, problems: Problems) -> None:
    """Record a problem unless M = M^T and M >= 0 (M > 0 when ``definite``)."""
    scale = max(1.0, float(np.max(np.abs(M))))
    asym = float(np.max(np.abs(M - M.T)))
    if asym > SYMMETRY_RTOL * scale:
        problems.add(f"{name} is not symmetric: max |M - M^T| = {asym:.3g}")
        return
    low = float(np.min(np.linalg.eigvalsh((M + M.T) / 2)))
    if definite and not low > SYMMETRY_RTOL * scale:
        problems.add(f"{name} is not positive definite: smallest eigenvalue {low:.6g}")
    elif not definite and low < -SYMMETRY_RTOL * scale:
        problems.add(f"{name} is not positive semidefinite: smallest eigenvalue {low:.6g}")


def _require_pbh(A: np.ndarray, B: np.ndarray, *, only_unstable: bool) -> None:
    """Raise ConfigurationError naming every mode whose pair fails the PBH test."""
    problems = Problems()
    _checks.pbh(problems, A, B, only_unstable=only_unstable)
    problems.raise_if_any()


def check_hurwitz(A, B, K) -> None:
    """Raise unless every A_i + B_i K_i is Hurwitz (all eigenvalues with Re < 0).

    Parameters
    ----------
    A, B, K : ndarray, shapes (p, n, n), (p, n, m), (p, m, n)

    Raises
    ------
    ConfigurationError
        Naming each mode whose closed loop is not Hurwitz and its rightmost eigenvalue.
    """
    problems = Problems()
    _checks.closed_loops(problems, np.asarray(A), np.asarray(B), np.asarray(K),
                         "; with u = +K x a scipy gain must be negated")
    problems.raise_if_any()


# ----------------------------------------------------------------------------- gains


def _pole_sets(poles, p: int, n: int) -> np.ndarray:
    """Validate poles as (n,) shared by all modes or (p, n) per mode."""
    try:
        P = np.array(poles, dtype=complex)
    except (TypeError, ValueError):
        raise ConfigurationError(f"poles: expected numbers, got {poles!r}") from None
    if P.ndim == 1:
        P = np.broadcast_to(P, (p, P.shape[0]))
    if P.ndim != 2 or P.shape != (p, n):
        raise DimensionError(f"poles: shape {np.shape(poles)}; expected ({n},) or ({p}, {n})")
    if not np.all(np.isfinite(P)):
        raise ConfigurationError("poles: every pole must be finite")
    return P


def place_gains(A, B, poles) -> np.ndarray:
    """Pole-placement gains K_i with eig(A_i + B_i K_i) = poles (u = +K x).

    Wraps :func:`scipy.signal.place_poles` and negates its gain.

    Parameters
    ----------
    A : array_like, shape (p, n, n) or (n, n)
    B : array_like, shape (p, n, m) or (n, m)
    poles : array_like, shape (n,) or (p, n)
        The closed-loop poles, shared by every mode or given per mode; complex poles
        must come in conjugate pairs.

    Returns
    -------
    K : ndarray, shape (p, m, n), or (m, n) for a single pair

    Raises
    ------
    DimensionError
        For inconsistent shapes.
    ConfigurationError
        For non-finite entries, an uncontrollable pair (PBH test on every eigenvalue),
        poles scipy cannot place (multiplicity above rank B, unpaired complex pole), or
        placed poles further than 1e-6 (relative) from the request.

    Examples
    --------
    >>> place_gains([[1.0, 1.0], [1.0, 2.0]], [[0.0], [1.0]], [-2, -3]).round(6)
    array([[-13.,  -8.]])
    """
    As, Bs, single = _stacked_pair(A, B)
    p, n, _ = As.shape
    P = _pole_sets(poles, p, n)
    _require_pbh(As, Bs, only_unstable=False)
    gains = np.stack([_place_one(i, a, b, P[i]) for i, (a, b) in enumerate(zip(As, Bs))])
    return gains[0] if single else gains


def _place_one(i: int, a: np.ndarray, b: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Place the poles of one mode (0-based index i) and verify them."""
    import scipy.signal  # here, not at the top: it imports scipy.stats (about a second)

    want = poles.real if np.all(poles.imag == 0) else poles
    try:
        result = scipy.signal.place_poles(a, b, want)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ConfigurationError(f"mode {i + 1}: cannot place poles "
                                 f"[{_checks.plain_numbers(poles)}]: {exc}") from None
    k = -np.asarray(result.gain_matrix, dtype=float)
    got = np.sort_complex(np.linalg.eigvals(a + b @ k))
    err = float(np.max(np.abs(got - np.sort_complex(poles)) / (1 + np.abs(poles))))
    if err > 1e-6:
        raise ConfigurationError(f"mode {i + 1}: placed poles [{_checks.plain_numbers(got)}] "
                                 "differ from the requested "
                                 f"[{_checks.plain_numbers(np.sort_complex(poles))}] "
                                 f"(relative error {err:.2g})")
    return k


def lqr_gains(A, B, Q, R) -> np.ndarray:
    """LQR gains K_i = -R_i^{-1} B_i^T P_i from the continuous algebraic Riccati equation.

    P_i solves A_i^T P + P A_i - P B_i R_i^{-1} B_i^T P + Q_i = 0
    (:func:`scipy.linalg.solve_continuous_are`); the gain is for u = +K x, so the closed
    loop A_i + B_i K_i minimises int x^T Q_i x + u^T R_i u.

    Parameters
    ----------
    A : array_like, shape (p, n, n) or (n, n)
    B : array_like, shape (p, n, m) or (n, m)
    Q : array_like, shape (n, n) or (p, n, n)
        State weights, Q = Q^T >= 0, shared by the modes or per mode.
    R : array_like, shape (m, m) or (p, m, m)
        Input weights, R = R^T > 0.

    Returns
    -------
    K : ndarray, shape (p, m, n), or (m, n) for a single pair

    Raises
    ------
    DimensionError
        For inconsistent shapes.
    ConfigurationError
        For non-finite entries, Q not symmetric positive semidefinite, R not symmetric
        positive definite, a non-stabilizable pair (PBH), a Riccati solver failure, or a
        resulting closed loop that is not Hurwitz (e.g. (Q, A) not detectable).
    """
    As, Bs, single = _stacked_pair(A, B)
    p, n, m = Bs.shape
    Qs = _stacked_square(Q, p, n, "Q")
    Rs = _stacked_square(R, p, m, "R")
    problems = Problems()
    for i in range(p):
        _check_symmetric(Qs[i], f"Q[{i + 1}]", definite=False, problems=problems)
        _check_symmetric(Rs[i], f"R[{i + 1}]", definite=True, problems=problems)
    problems.raise_if_any()
    _require_pbh(As, Bs, only_unstable=True)
    gains = np.stack([_lqr_one(i, As[i], Bs[i], Qs[i], Rs[i]) for i in range(p)])
    check_hurwitz(As, Bs, gains)
    return gains[0] if single else gains


def _lqr_one(i, a, b, q, r) -> np.ndarray:
    """Solve one Riccati equation and return the (negated) LQR gain."""
    try:
        P = scipy.linalg.solve_continuous_are(a, b, q, r)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ConfigurationError(f"mode {i + 1}: the Riccati equation has no stabilizing "
                                 f"solution ({exc})") from None
    return -np.linalg.solve(r, b.T @ P)


# ----------------------------------------------------------------------------- averages


def _matrix_stack(matrices, name: str = "matrices") -> np.ndarray:
    """Validate a non-empty stack (p, r, c) of finite matrices (vectors become columns)."""
    problems = Problems()
    items = list(matrices)
    if not items:
        raise DimensionError(f"{name}: at least one matrix is required")
    first = np.asarray(items[0], dtype=float)
    shape = (first.shape[0], 1) if first.ndim == 1 else first.shape
    Ms = [problems.array(np.reshape(x, shape) if np.ndim(x) == 1 else x,
                         f"{name}[{i + 1}]", 2, shape) for i, x in enumerate(items)]
    problems.raise_if_any()
    return np.stack(Ms)


def elementwise_mean(matrices) -> np.ndarray:
    """Element-wise mean (1/p) sum_i Y_i, the simple choice of A_bar, B_bar below (9).

    Parameters
    ----------
    matrices : array_like, shape (p, r, c)

    Returns
    -------
    ndarray, shape (r, c)
    """
    return _matrix_stack(matrices).mean(axis=0)


def _norm_key(norm):
    """Normalise the norm argument to one of 2, 1, 'inf', 'fro'."""
    if isinstance(norm, str):
        key = norm.lower()
    elif isinstance(norm, (int, float)) and not isinstance(norm, bool):
        key = "inf" if math.isinf(norm) and norm > 0 else norm
    else:
        key = None
    if key not in NORMS:
        raise ConfigurationError(f"norm: {norm!r} is not one of 2, 1, inf ('inf'), 'fro'")
    return key


def _cvx_norm(expr, key):
    """cvxpy expression of the induced norm (2, 1, inf) or the Frobenius norm."""
    cp = _cvxpy()
    if key == 2:
        return cp.sigma_max(expr) if min(expr.shape) > 1 else cp.norm(cp.vec(expr, order="C"), 2)
    if key == "fro":
        return cp.norm(expr, "fro")
    return cp.norm(expr, 1 if key == 1 else "inf")


def _np_norm(M: np.ndarray, key) -> float:
    """numpy value of the same norm."""
    return float(np.linalg.norm(M, np.inf if key == "inf" else key))


#: Tight solver settings used first, then cvxpy's defaults if the solver gives up.
_TIGHT = {"CLARABEL": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9,
                       "max_iter": 1000},
          "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200_000}}


def _solve(problem: cp.Problem, solver: str, what: str, tight: bool) -> None:
    """Solve and raise SolverError unless the status is optimal."""
    cp = _cvxpy()
    options = _TIGHT.get(solver, {}) if tight else {}
    try:
        problem.solve(solver=solver, **options)
    except cp.error.SolverError as exc:
        raise SolverError(f"{what}: solver {solver} failed ({exc})", "solver_error") from None
    if problem.status != cp.OPTIMAL:
        raise SolverError(f"{what}: solver {solver} returned status {problem.status!r}; "
                          "expected 'optimal'", problem.status)


def _pick_solver(solver: str | None) -> str:
    """The requested solver, or CLARABEL, else SCS; error if unavailable."""
    installed = _cvxpy().installed_solvers()
    if solver is None:
        for name in ("CLARABEL", "SCS"):
            if name in installed:
                return name
        raise SolverError(f"no conic solver installed (cvxpy has {installed}); "
                          "install clarabel or scs")
    if not isinstance(solver, str) or solver.upper() not in installed:
        raise ConfigurationError(f"solver: {solver!r} is not installed; available: {installed}")
    return solver.upper()


def average_matrices(matrices, norm=2, *, solver: str | None = None):
    """Chebyshev centre of a set of matrices, problems (8)-(9), made unique.

    Stage 1 solves (8) (or (9) for gains)::

        r* = min_{Y, R} R   subject to   |Y - Y_i| <= R,  i = 1..p

    for the chosen norm. When the norm is Euclidean on the entries (``'fro'``, or the
    2-norm of a row or column such as B_i, K_i) the minimiser is unique: it is the
    circumcentre of the active points, and the solver's answer is polished to it
    (KKT: the centre is the dual-weighted mean of the active Y_i). Otherwise (induced
    2-norm of a matrix, 1- and inf-norms) the minimiser is in general not unique (the
    paper's printed A_bar is one of many) and stage 2 returns the canonical one: the
    unique minimiser of the strictly convex ``|Y - mean_i Y_i|_F^2`` subject to
    ``|Y - Y_i| <= r* (1 + rtol)``, with rtol = 1e-8 under tight solver tolerances
    (1e-9), falling back to rtol = 1e-6 under the solver's defaults if it gives up. The
    result is deterministic and, among the optimal centres, the one closest to the
    element-wise mean. Both stages work on the data divided by max |Y_i|.

    Parameters
    ----------
    matrices : array_like, shape (p, r, c)
        The set Y_1..Y_p (A_i, B_i or K_i); 1-D entries are taken as columns.
    norm : {2, 1, inf, 'inf', 'fro'}
        Induced 2-norm (sigma_max, the paper's choice), induced 1-norm (max column sum),
        induced inf-norm (max row sum) or the Frobenius norm.
    solver : str, optional
        An installed cvxpy solver; default CLARABEL (else SCS).

    Returns
    -------
    center : ndarray, shape (r, c)
    radius : float
        max_i |center - Y_i|, evaluated with numpy for the returned centre.

    Raises
    ------
    DimensionError, ConfigurationError
        For bad shapes, non-finite entries, an unknown norm or solver.
    SolverError
        When a stage does not end with status 'optimal'.

    Examples
    --------
    >>> c, r = average_matrices([[[0.0], [1.0]], [[0.0], [1.1]]])
    >>> c.round(6).ravel().tolist(), round(r, 6)
    ([0.0, 1.05], 0.05)
    """
    key = _norm_key(norm)
    Y = _matrix_stack(matrices)
    name = _pick_solver(solver)
    if Y.shape[0] == 1:
        return Y[0].copy(), 0.0
    scale = float(np.max(np.abs(Y)))
    if scale == 0.0:
        return np.zeros_like(Y[0]), 0.0
    center = _canonical_center(Y / scale, key, name) * scale
    radius = max(_np_norm(center - y, key) for y in Y)
    return center, radius


def _euclidean(key, shape) -> bool:
    """True when the norm is the Euclidean norm of the entries (unique centre)."""
    return key == "fro" or (key == 2 and min(shape) == 1)


def _canonical_center(Y: np.ndarray, key, solver: str) -> np.ndarray:
    """Stage 1 (min radius), then the polish or stage 2 described in average_matrices."""
    cp = _cvxpy()
    X, R = cp.Variable(Y.shape[1:]), cp.Variable(nonneg=True)
    dist = [_cvx_norm(X - y, key) for y in Y]
    constraints = [d <= R for d in dist]
    _solve(cp.Problem(cp.Minimize(R), constraints), solver, "average (stage 1)", tight=True)
    if _euclidean(key, Y.shape[1:]):
        weights = np.array([max(float(c.dual_value), 0.0) for c in constraints])
        return _circumcenter(Y, weights, np.asarray(X.value, dtype=float))
    r_star, mean = float(R.value), Y.mean(axis=0)
    try:
        return _closest_to_mean(X, dist, mean, r_star * (1 + 1e-8), solver, tight=True)
    except SolverError:
        return _closest_to_mean(X, dist, mean, r_star * (1 + 1e-6), solver, tight=False)


def _closest_to_mean(X, dist, mean, cap: float, solver: str, tight: bool) -> np.ndarray:
    """Stage 2: argmin |X - mean|_F^2 subject to every distance <= cap."""
    cp = _cvxpy()
    stage2 = cp.Problem(cp.Minimize(cp.sum_squares(X - mean)), [d <= cap for d in dist])
    _solve(stage2, solver, "average (stage 2)", tight=tight)
    return np.asarray(X.value, dtype=float).reshape(mean.shape)


def _circumcenter(Y: np.ndarray, weights: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Exact minimum-enclosing-ball centre from the active set (dual weights > 0).

    The centre is the circumcentre of the active points within their affine hull; it is
    accepted only if it is a convex combination of them and encloses every point at the
    solver's radius (to 1e-9), otherwise the solver's centre is returned.
    """
    pts = Y.reshape(Y.shape[0], -1)
    active = pts[weights > 1e-6 * max(float(weights.sum()), 1e-300)]
    if len(active) == 0:
        return fallback
    V = (active[1:] - active[0]).T
    if V.size:
        rhs = 0.5 * np.sum((active[1:] - active[0]) ** 2, axis=1)
        coef = np.linalg.lstsq(V.T @ V, rhs, rcond=None)[0]
        center = active[0] + V @ coef
    else:
        center = active[0]
    lam = np.linalg.lstsq(np.vstack([active.T, np.ones(len(active))]),
                          np.append(center, 1.0), rcond=None)[0]
    radius = float(np.linalg.norm(center - active[0]))
    ref = max(float(np.max(np.linalg.norm(pts - fallback.ravel(), axis=1))), 1e-300)
    ok = np.all(lam >= -1e-9) and np.all(np.linalg.norm(pts - center, axis=1) <= ref + 1e-9)
    return center.reshape(Y.shape[1:]) if ok and radius <= ref + 1e-9 else fallback


# ----------------------------------------------------------------------------- Lyapunov


def lyapunov_matrices(A, B, K, Q) -> np.ndarray:
    """Lyapunov matrices S_i of (13): (A_i + B_i K_i)^T S_i + S_i (A_i + B_i K_i) = -Q_i.

    Uses :func:`scipy.linalg.solve_continuous_lyapunov`, which solves a X + X a^H = q, with
    a = (A_i + B_i K_i)^T and q = -Q_i. Each solution is symmetrised, its relative residual
    |H^T S + S H + Q|_F / |Q|_F checked against 1e-9 and S_i > 0 verified.

    Parameters
    ----------
    A : array_like, shape (p, n, n)
    B : array_like, shape (p, n, m)
    K : array_like, shape (p, m, n)
        Gains for u = +K x.
    Q : array_like, shape (n, n) or (p, n, n)
        Q_i = Q_i^T > 0, shared or per mode.

    Returns
    -------
    S : ndarray, shape (p, n, n)

    Raises
    ------
    DimensionError
        For inconsistent shapes.
    ConfigurationError
        For non-finite entries, a Q_i that is not symmetric positive definite, a closed
        loop A_i + B_i K_i that is not Hurwitz (naming the mode), or a residual or S_i > 0
        check that fails.
    """
    As, Bs = check_modes(A, B)
    p, n, m = Bs.shape
    Ks = _stacked_gains(K, p, m, n, single=False)
    Qs = _stacked_square(Q, p, n, "Q")
    problems = Problems()
    for i in range(p):
        _check_symmetric(Qs[i], f"Q[{i + 1}]", definite=True, problems=problems)
    problems.raise_if_any()
    check_hurwitz(As, Bs, Ks)
    return np.stack([_lyap_one(i, As[i] + Bs[i] @ Ks[i], Qs[i]) for i in range(p)])


def _lyap_one(i: int, H: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Solve H^T S + S H = -Q for one mode and check the result."""
    S = scipy.linalg.solve_continuous_lyapunov(H.T, -Q)
    S = (S + S.T) / 2
    res = float(np.linalg.norm(H.T @ S + S @ H + Q) / np.linalg.norm(Q))
    if not res <= LYAPUNOV_RTOL:
        raise ConfigurationError(f"mode {i + 1}: Lyapunov residual {res:.3g} exceeds "
                                 f"{LYAPUNOV_RTOL:g}")
    low = float(np.min(np.linalg.eigvalsh(S)))
    if not low > 0:
        raise ConfigurationError(f"mode {i + 1}: S[{i + 1}] is not positive definite "
                                 f"(smallest eigenvalue {low:.6g})")
    return S
