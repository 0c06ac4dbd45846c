"""Tests of controllers.design on the paper's example (Section 4) and independent oracles."""

from __future__ import annotations

import itertools

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linprog

from controllers import design
from controllers.design import (
    SolverError,
    average_matrices,
    elementwise_mean,
    lqr_gains,
    lyapunov_matrices,
    place_gains,
)
from swdelay.errors import ConfigurationError, DimensionError

A = np.array([[[1, 1], [1, 2]], [[0.97, 1.15], [1.06, 2.09]], [[1.08, 1.2], [1.14, 2.13]]])
B = np.array([[[0], [1]], [[0], [1.05]], [[0], [1.1]]])
Q = np.array([np.eye(2), 3 * np.eye(2), 2 * np.eye(2)])
K_PAPER = np.array([[[-13, -8]], [[-10.7742, -7.6762]], [[-10.5564, -7.4636]]])
A_BAR_PAPER = np.array([[1.0280, 1.1077], [1.0837, 2.0562]])
S_PAPER = np.array([[[3.1, 0.3], [0.3, 0.1333]], [[9.168, 1.0113], [1.0113, 0.4255]],
                    [[6.0907, 0.6302], [0.6302, 0.2742]]])


@pytest.fixture(scope="module")
def K():
    return place_gains(A, B, [-2, -3])


def radius(center, mats, ord=2):
    return max(np.linalg.norm(center - m, ord) for m in mats)


# ------------------------------------------------------------------------- place_gains


def test_place_gains_paper(K):
    assert K.shape == (3, 1, 2)
    np.testing.assert_allclose(K, K_PAPER, atol=5e-5)
    for a, b, k in zip(A, B, K):
        np.testing.assert_allclose(np.sort(np.linalg.eigvals(a + b @ k).real), [-3, -2],
                                   atol=1e-9)


def test_place_gains_single_pair_and_per_mode_poles():
    k = place_gains(A[0], [0.0, 1.0], [-2, -3])
    assert k.shape == (1, 2)
    np.testing.assert_allclose(k, [[-13, -8]], atol=1e-10)
    poles = [[-1, -2], [-3, -4], [-1 + 1j, -1 - 1j]]
    Ks = place_gains(A, B, poles)
    for a, b, k, want in zip(A, B, Ks, poles):
        got = np.sort_complex(np.linalg.eigvals(a + b @ k))
        np.testing.assert_allclose(got, np.sort_complex(want), atol=1e-9)


def test_place_gains_errors():
    with pytest.raises(DimensionError, match=r"B\[2\]: 3 rows, expected 2"):
        place_gains(A, [B[0], np.zeros((3, 1)), B[2]], [-2, -3])
    with pytest.raises(ConfigurationError, match=r"A\[2\]: entry \[1, 1\] is nan"):
        place_gains([A[0], np.where(np.eye(2) > 0, np.nan, 1.0), A[2]], B, [-2, -3])
    with pytest.raises(ConfigurationError, match=r"mode 1: .* not controllable: eigenvalue 2 "):
        place_gains(np.diag([1.0, 2.0]), [[1.0], [0.0]], [-2, -3])
    with pytest.raises(DimensionError, match=r"poles: shape \(3,\); expected \(2,\)"):
        place_gains(A, B, [-1, -2, -3])
    with pytest.raises(ConfigurationError, match="poles: every pole must be finite"):
        place_gains(A, B, [-1, np.inf])
    with pytest.raises(ConfigurationError, match="mode 1: cannot place poles"):
        place_gains(A, B, [-1 + 1j, -2])
    with pytest.raises(ConfigurationError, match="poles: expected numbers"):
        place_gains(A, B, ["a", "b"])


# ------------------------------------------------------------------------- lqr_gains


def test_lqr_gains_scalar_closed_form():
    a, b, q, r = 1.5, 2.0, 3.0, 0.5
    k = lqr_gains([[a]], [[b]], [[q]], [[r]])
    # ARE: 2 a P - b^2 P^2 / r + q = 0, K = -b P / r
    P = r * (a + np.sqrt(a * a + b * b * q / r)) / b**2
    np.testing.assert_allclose(k, [[-b * P / r]], rtol=1e-12)


def test_lqr_gains_modes(K):
    Ks = lqr_gains(A, B, np.eye(2), [[1.0]])
    assert Ks.shape == (3, 1, 2)
    for a, b, k in zip(A, B, Ks):
        P = scipy.linalg.solve_continuous_are(a, b, np.eye(2), np.eye(1))
        np.testing.assert_allclose(k, -b.T @ P, rtol=1e-10)
        assert np.max(np.linalg.eigvals(a + b @ k).real) < 0
    # stabilizable but not controllable is accepted
    k = lqr_gains(np.diag([-1.0, 1.0]), [[0.0], [1.0]], np.eye(2), [[1.0]])
    assert np.max(np.linalg.eigvals(np.diag([-1.0, 1.0]) + np.array([[0], [1]]) @ k).real) < 0


@pytest.mark.parametrize("Qw, Rw, match", [
    ([[1.0, 0.5], [0.0, 1.0]], [[1.0]], r"Q\[1\] is not symmetric"),
    ([[1.0, 0.0], [0.0, -1.0]], [[1.0]], r"Q\[1\] is not positive semidefinite"),
    (np.eye(2), [[0.0]], r"R\[1\] is not positive definite"),
    (np.eye(2), [[np.inf]], r"R\[1\]: entry \[1, 1\] is inf"),
    (np.eye(3), [[1.0]], r"Q\[1\]: 3 rows, expected 2"),
    ([np.eye(2)] * 2, [[1.0]], "Q: 2 matrices for 3 modes"),
])
def test_lqr_gains_bad_weights(Qw, Rw, match):
    with pytest.raises(ConfigurationError, match=match):
        lqr_gains(A, B, Qw, Rw)


def test_lqr_gains_not_stabilizable_or_no_solution():
    with pytest.raises(ConfigurationError, match=r"mode 1: .* not stabilizable: eigenvalue 1 "):
        lqr_gains(np.diag([1.0, -1.0]), [[0.0], [1.0]], np.eye(2), [[1.0]])
    # (Q, A) not detectable at an eigenvalue on the imaginary axis: no stabilizing solution
    with pytest.raises(ConfigurationError, match="Riccati|Hurwitz"):
        lqr_gains(np.diag([0.0, -1.0]), [[1.0], [1.0]], np.zeros((2, 2)), [[1.0]])


# ------------------------------------------------------------------------- averages


def test_elementwise_mean():
    np.testing.assert_allclose(elementwise_mean(A), A.sum(axis=0) / 3, rtol=1e-15)
    np.testing.assert_allclose(elementwise_mean([[0, 1], [0, 1.1]]), [[0], [1.05]])


def test_average_matrices_paper(K):
    K_bar, rK = average_matrices(K)
    np.testing.assert_allclose(K_bar, [[-11.7782, -7.7318]], atol=5e-5)
    # unique: the midpoint of K_1, K_3 (the triangle is obtuse at K_2)
    np.testing.assert_allclose(K_bar, (K[0] + K[2]) / 2, atol=1e-9)
    assert rK == pytest.approx(1.2509, abs=5e-5)
    B_bar, rB = average_matrices(B)
    np.testing.assert_allclose(B_bar, [[0], [1.05]], atol=1e-9)
    assert rB == pytest.approx(0.05, abs=1e-9)
    A_bar, rA = average_matrices(A)
    assert rA == pytest.approx(0.14051, abs=1e-4)   # regression pin; oracle: the next line
    assert radius(A_bar, A) == pytest.approx(rA, rel=1e-12)


def test_paper_A_bar_attains_optimum_within_its_rounding():
    _, r_star = average_matrices(A)
    # |rounding|_2 <= |rounding|_F <= 2 * 5e-5
    assert r_star - 1e-9 <= radius(A_BAR_PAPER, A) <= r_star + 1e-4
    # an optimal centre exists inside the printed 4-digit box
    X, R = cp.Variable((2, 2)), cp.Variable()
    cons = [cp.sigma_max(X - a) <= R for a in A] + [cp.abs(X - A_BAR_PAPER) <= 5e-5]
    cp.Problem(cp.Minimize(R), cons).solve(solver="CLARABEL")
    assert R.value == pytest.approx(r_star, abs=1e-7)


def test_average_matrices_canonical_closest_to_mean():
    c1, r1 = average_matrices(A)
    c2, r2 = average_matrices(A.copy())
    np.testing.assert_array_equal(c1, c2)
    assert r1 == r2
    mean = A.mean(axis=0)
    # another optimal centre (inside the printed box) is further from the mean
    X, R = cp.Variable((2, 2)), cp.Variable()
    cons = [cp.sigma_max(X - a) <= R for a in A] + [cp.abs(X - A_BAR_PAPER) <= 5e-5]
    cp.Problem(cp.Minimize(R), cons).solve(solver="CLARABEL")
    assert np.linalg.norm(c1 - mean) < np.linalg.norm(X.value - mean)
    # a step towards the mean leaves the optimal set
    for t in (1e-3, 1e-2, 0.1):
        assert radius(c1 + t * (mean - c1), A) > r1 * (1 + 1e-8)
    # scale invariance of the rule
    c3, r3 = average_matrices(1000 * A)
    np.testing.assert_allclose(c3, 1000 * c1, rtol=1e-5)
    assert r3 == pytest.approx(1000 * r1, rel=1e-8)


def _induced_lp(mats, which):
    """min R s.t. |X - Y_i|_{1 or inf} <= R, by linprog (HiGHS): an independent oracle."""
    p, r, c = mats.shape
    nx = r * c
    # variables: X (nx), T = |X - Y_i| entrywise (p * nx), R
    nvar = nx + p * nx + 1
    A_ub, b_ub = [], []
    for i, (j, k) in itertools.product(range(p), itertools.product(range(r), range(c))):
        x, t = j * c + k, nx + i * nx + j * c + k
        for s in (1, -1):
            row = np.zeros(nvar)
            row[x], row[t] = s, -1
            A_ub.append(row)
            b_ub.append(s * mats[i, j, k])
    groups = [[(j, k) for j in range(r)] for k in range(c)] if which == 1 else \
        [[(j, k) for k in range(c)] for j in range(r)]
    for i, g in itertools.product(range(p), groups):
        row = np.zeros(nvar)
        for j, k in g:
            row[nx + i * nx + j * c + k] = 1
        row[-1] = -1
        A_ub.append(row)
        b_ub.append(0.0)
    cost = np.zeros(nvar)
    cost[-1] = 1
    res = linprog(cost, A_ub=np.array(A_ub), b_ub=b_ub, bounds=[(None, None)] * nvar)
    return res.fun


def _meb_brute(points):
    """Minimum enclosing ball of 3 points: a pair's midpoint or the circumcentre."""
    best = None
    cands = [(points[i] + points[j]) / 2 for i, j in itertools.combinations(range(3), 2)]
    a, b, c = points
    M = np.array([b - a, c - a])
    coef = np.linalg.lstsq(M @ M.T, 0.5 * np.sum(M**2, axis=1), rcond=None)[0]
    cands.append(a + M.T @ coef)
    for x in cands:
        rad = max(np.linalg.norm(x - q) for q in points)
        if best is None or rad < best[1] - 1e-12:
            best = (x, rad)
    return best


@pytest.mark.parametrize("norm", [1, np.inf, "inf"])
def test_average_matrices_polyhedral_norms(norm, K):
    which = 1 if norm == 1 else "inf"
    ord_ = 1 if norm == 1 else np.inf
    for mats in (A, B, K):
        center, r = average_matrices(mats, norm)
        assert radius(center, mats, ord_) == pytest.approx(r, rel=1e-12)
        assert r == pytest.approx(_induced_lp(mats, which), rel=1e-6, abs=1e-9)


def test_average_matrices_frobenius_and_2_norm_orderings(K):
    for mats in (A, B, K):
        cf, rf = average_matrices(mats, "fro")
        x, rad = _meb_brute(mats.reshape(3, -1))
        np.testing.assert_allclose(cf.ravel(), x, atol=1e-9)
        assert rf == pytest.approx(rad, rel=1e-9)
        c2, r2 = average_matrices(mats, 2)
        assert r2 <= rf + 1e-9  # sigma_max <= Frobenius
        pair = max(np.linalg.norm(a - b, 2) for a, b in itertools.combinations(mats, 2))
        assert r2 >= pair / 2 - 1e-9  # triangle inequality


def test_average_matrices_trivial_cases():
    c, r = average_matrices([A[0]])
    np.testing.assert_array_equal(c, A[0])
    assert r == 0.0
    c, r = average_matrices(np.zeros((3, 2, 2)))
    assert r == 0.0 and not c.any()
    c, r = average_matrices([A[1], A[1]])
    np.testing.assert_allclose(c, A[1], atol=1e-7)


@pytest.mark.parametrize("solver", ["SCS", "clarabel"])
def test_average_matrices_solver_choice(solver, K):
    c, r = average_matrices(K, solver=solver)
    np.testing.assert_allclose(c, [[-11.7782, -7.7318]], atol=5e-5)


def test_average_matrices_errors():
    with pytest.raises(ConfigurationError, match=r"norm: 3 is not one of 2, 1, inf"):
        average_matrices(A, 3)
    with pytest.raises(ConfigurationError, match=r"norm: 'nuc' is not one of"):
        average_matrices(A, "nuc")
    with pytest.raises(ConfigurationError, match=r"norm: True is not one of"):
        average_matrices(A, True)
    with pytest.raises(DimensionError, match=r"matrices\[2\]: 3 rows, expected 2"):
        average_matrices([A[0], np.zeros((3, 2))])
    with pytest.raises(DimensionError, match="at least one matrix"):
        average_matrices([])
    with pytest.raises(ConfigurationError, match=r"matrices\[3\]: entry \[1, 2\] is inf"):
        average_matrices([A[0], A[1], np.array([[1, np.inf], [1, 1]])])
    with pytest.raises(ConfigurationError, match="solver: 'NOPE' is not installed"):
        average_matrices(A, solver="NOPE")


def test_average_matrices_solver_failures(monkeypatch):
    def infeasible(self, *args, **kwargs):
        self._status = "infeasible"

    monkeypatch.setattr(cp.Problem, "solve", infeasible)
    monkeypatch.setattr(cp.Problem, "status", property(lambda self: self._status))
    with pytest.raises(SolverError, match=r"stage 1.*status 'infeasible'") as info:
        average_matrices(A)
    assert info.value.status == "infeasible"

    def crash(self, *args, **kwargs):
        raise cp.error.SolverError("boom")

    monkeypatch.setattr(cp.Problem, "solve", crash)
    with pytest.raises(SolverError, match=r"stage 1\): solver CLARABEL failed \(boom\)"):
        average_matrices(A)


def test_average_matrices_stage2_fallback(monkeypatch):
    _, r_star = average_matrices(A)
    real = design._solve
    calls = []

    def flaky(problem, solver, what, tight):
        calls.append((what, tight))
        if what.endswith("(stage 2)") and tight:
            raise SolverError("tight stage 2 gave up", "solver_error")
        return real(problem, solver, what, tight)

    monkeypatch.setattr(design, "_solve", flaky)
    c, r = average_matrices(A)
    assert calls[-1] == ("average (stage 2)", False)
    assert r_star <= r <= r_star * (1 + 2e-6)

    def always(problem, solver, what, tight):
        if what.endswith("(stage 2)"):
            raise SolverError(f"{what}: failed", "solver_error")
        return real(problem, solver, what, tight)

    monkeypatch.setattr(design, "_solve", always)
    with pytest.raises(SolverError, match=r"stage 2.*failed"):
        average_matrices(A)


# ------------------------------------------------------------------------- Lyapunov


def test_lyapunov_matrices(K):
    S = lyapunov_matrices(A, B, K, Q)
    for a, b, k, q, s in zip(A, B, K, Q, S):
        H = a + b @ k
        assert np.linalg.norm(H.T @ s + s @ H + q) <= 1e-12 * np.linalg.norm(q)
        np.testing.assert_array_equal(s, s.T)
        assert np.min(np.linalg.eigvalsh(s)) > 0
    np.testing.assert_allclose(S[0], S_PAPER[0], atol=5e-5)
    # a shared Q broadcasts
    np.testing.assert_allclose(lyapunov_matrices(A, B, K, np.eye(2))[0], S[0], rtol=1e-14)


def test_printed_S2_S3_do_not_solve_13(K):
    for i in (1, 2):
        H = A[i] + B[i] @ K[i]
        res = np.linalg.norm(H.T @ S_PAPER[i] + S_PAPER[i] @ H + Q[i]) / np.linalg.norm(Q[i])
        assert res > 0.05


def test_lyapunov_errors(K):
    with pytest.raises(ConfigurationError, match=r"mode 2: A\[2\] \+ B\[2\] K\[2\] is not Hurwitz"):
        lyapunov_matrices(A, B, [K[0], -K[1], K[2]], Q)
    with pytest.raises(ConfigurationError, match=r"Q\[3\] is not positive definite"):
        lyapunov_matrices(A, B, K, [Q[0], Q[1], np.diag([1.0, 0.0])])
    with pytest.raises(ConfigurationError, match=r"Q\[1\] is not symmetric"):
        lyapunov_matrices(A, B, K, [[1.0, 1.0], [0.0, 1.0]])
    with pytest.raises(DimensionError, match=r"K\[2\]: 3 columns, expected 2"):
        lyapunov_matrices(A, B, [K[0], np.zeros((1, 3)), K[2]], Q)
    with pytest.raises(DimensionError, match="K: 2 gain matrices for 3 modes"):
        lyapunov_matrices(A, B, K[:2], Q)
    with pytest.raises(ConfigurationError, match=r"K\[1\]: entry \[1, 1\] is nan"):
        lyapunov_matrices(A, B, [[[np.nan, 1.0]], K[1], K[2]], Q)
    with pytest.raises(DimensionError, match="3 A matrices but 2 B matrices"):
        lyapunov_matrices(A, B[:2], K, Q)


def test_lyapunov_residual_and_definiteness_checks(monkeypatch, K):
    monkeypatch.setattr(scipy.linalg, "solve_continuous_lyapunov", lambda a, q: -q)
    with pytest.raises(ConfigurationError, match=r"mode 1: Lyapunov residual .* exceeds 1e-09"):
        lyapunov_matrices(A, B, K, Q)
    monkeypatch.setattr(design, "LYAPUNOV_RTOL", np.inf)
    monkeypatch.setattr(scipy.linalg, "solve_continuous_lyapunov", lambda a, q: q)
    with pytest.raises(ConfigurationError, match=r"mode 1: S\[1\] is not positive definite"):
        lyapunov_matrices(A, B, K, Q)
