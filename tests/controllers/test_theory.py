"""Tests of controllers.theory: the paper's example, published numbers, independent checks."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import scipy.linalg
from scipy.signal import place_poles

from controllers import theory
from controllers.design import average_matrices, place_gains
from controllers.theory import certificate_u1, certificate_u2, epsilon, epsilon_bar, lam
from swdelay.errors import ConfigurationError, DimensionError

A = np.array([[[1, 1], [1, 2]], [[0.97, 1.15], [1.06, 2.09]], [[1.08, 1.2], [1.14, 2.13]]])
B = np.array([[[0], [1]], [[0], [1.05]], [[0], [1.1]]])
Q = np.array([np.eye(2), 3 * np.eye(2), 2 * np.eye(2)])
D, TAU_D = 1.0, 0.9


@pytest.fixture(scope="module")
def design():
    K = place_gains(A, B, [-2, -3])
    return K, average_matrices(A)[0], average_matrices(B)[0], average_matrices(K)[0]


@pytest.fixture(scope="module")
def certs(design):
    K, Ab, Bb, Kb = design
    out = {}
    for m in ("exact", "published"):
        out[1, m] = certificate_u1(A, B, K, Ab, Bb, Kb, Q, delay=D, tau_d=TAU_D, tau_d_max=3,
                                   method=m)
        out[2, m] = certificate_u2(A, B, K, Q, delay=D, tau_d=TAU_D, tau_d_max=3, method=m)
    return out


def independent(K, A_bar=None, B_bar=None):
    """The paper's constants written out again, without controllers.theory (2-norm)."""
    n2 = lambda M: np.linalg.norm(M, 2)  # noqa: E731
    S = [scipy.linalg.solve_continuous_lyapunov((a + b @ k).T, -q)
         for a, b, k, q in zip(A, B, K, Q)]
    MA = max(n2(a) for a in A)
    MB = max(n2(b) for b in B)
    MK = max(n2(k) for k in K)
    MH = max(n2(a + b @ k) for a, b, k in zip(A, B, K))
    bMA = MA if A_bar is None else max(MA, n2(A_bar))
    bMB = MB if B_bar is None else max(MB, n2(B_bar))
    nu1 = max(4 * MK**2 * D * np.exp(2 * MH * D) + 1,
              4 * MK**2 * D**2 * np.exp(2 * MH * D) * MB**2 + 2)
    lmb = lambda e, tau=0.0: e * np.exp((bMA + e) * D) * max(  # noqa: E731
        max(1, bMB) * (MK * (D - tau) + 1), 2 * MK * bMB * (D - tau) + e + MK + bMB)
    lq = [np.linalg.eigvalsh(q)[0] for q in Q]
    bi = [2 * n2(s @ b) ** 2 / q for s, b, q in zip(S, B, lq)]

    def conditions(e):  # (a11p) for every i and (a22p)
        L = lmb(e)
        a11 = all(0.5 * q - 2 * c * np.exp(D) * L**2 * (D * nu1 + 1) > 0 for q, c in zip(lq, bi))
        return a11 and 1 - 2 * np.exp(D) * L**2 * D * nu1 > 0

    def beta(e):  # (alpha1), (bita)
        L = lmb(e)
        return min(min(1 - 2 * np.exp(D) * L**2 * D * nu1,
                       (0.5 * q - 2 * c * np.exp(D) * L**2 * (D * nu1 + 1))
                       / np.linalg.eigvalsh(s)[-1]) for q, c, s in zip(lq, bi, S))

    k1 = min(min(np.linalg.eigvalsh(s)[0], c) for s, c in zip(S, bi))
    k2 = max(max(np.linalg.eigvalsh(s)[-1], c * np.exp(D)) for s, c in zip(S, bi))
    return dict(conditions=conditions, beta=beta, mu=k2 / k1, lmb=lmb, nu1=nu1, bi=bi, S=S,
                lq=lq)


# ------------------------------------------------------------------------- paper numbers


def test_epsilons(design, certs):
    K, Ab, Bb, Kb = design
    assert epsilon(A, B, K, Ab, Bb, Kb) == pytest.approx(1.2509, abs=5e-5)
    assert epsilon_bar(A, B, K) == pytest.approx(2.5018, abs=5e-5)
    printed = np.array([[1.0280, 1.1077], [1.0837, 2.0562]])
    assert epsilon(A, B, K, printed, Bb, [[-11.7782, -7.7318]]) == pytest.approx(1.2509, abs=1e-4)
    assert certs[1, "exact"].epsilon == pytest.approx(1.2509, abs=5e-5)
    assert certs[2, "published"].epsilon == pytest.approx(2.5018, abs=5e-5)


def test_published_numbers(certs):
    for thm in (1, 2):
        c = certs[thm, "published"]
        assert c.epsilon_star == pytest.approx(1.9687e-11, abs=0.0001e-11)
        assert c.tau_d_star == pytest.approx(21.00, abs=0.005)
        assert c.epsilon_dwell == pytest.approx(0.9 * c.epsilon_star, rel=1e-15)
        assert not c.epsilon_holds and not c.dwell_holds and not c.holds


def test_published_root_matches_companion_roots(certs):
    c = certs[1, "published"]
    for T in c.thresholds:
        for poly in theory._published_polynomials(T, c.bounds, D):
            roots = np.roots(poly)
            pos = roots[(abs(roots.imag) < 1e-8) & (roots.real > 0)].real
            assert len(pos) == 1
            assert theory._positive_root(poly) == pytest.approx(pos[0], rel=1e-4)


def test_exact_eps_star_is_the_boundary_of_a11p_a22p(design, certs):
    K, Ab, Bb, _ = design
    for thm, ref in ((1, independent(K, Ab, Bb)), (2, independent(K))):
        e = certs[thm, "exact"].epsilon_star
        # regression pin (this project's exact-mode value; the oracle is the next two lines)
        assert e == pytest.approx(1.98552e-11, rel=1e-5)
        assert ref["conditions"](e * (1 - 1e-9))
        assert not ref["conditions"](e * (1 + 1e-9))
        assert ref["lmb"](e) == pytest.approx(min(certs[thm, "exact"].thresholds), rel=1e-12)


def test_exact_dwell_constants(design, certs):
    K, Ab, Bb, _ = design
    ref = independent(K, Ab, Bb)
    c = certs[1, "exact"]
    assert c.mu == pytest.approx(ref["mu"], rel=1e-12)
    assert c.beta == pytest.approx(ref["beta"](c.epsilon_dwell), rel=1e-10)
    assert c.tau_d_star == pytest.approx(math.log(ref["mu"]) / ref["beta"](c.epsilon_dwell),
                                         rel=1e-10)
    assert c.tau_d_star == pytest.approx(41.139, abs=5e-3)   # regression pin (exact mode)
    assert c.nu_1 == pytest.approx(ref["nu1"], rel=1e-12)
    assert c.rho == pytest.approx(math.sqrt(2 * c.mu * c.nu_1 * c.nu_2), rel=1e-15)
    assert c.beta_design < 0 and c.tau_d_star_design == math.inf
    assert certs[2, "exact"].tau_d_star == pytest.approx(c.tau_d_star, rel=1e-12)


def test_alpha_and_xi_by_quadrature(design, certs):
    K, Ab, Bb, _ = design
    ref = independent(K, Ab, Bb)
    c = certs[1, "exact"]
    s = np.linspace(0, TAU_D, 20001)
    per_mode = []
    for q, bi, S in zip(ref["lq"], ref["bi"], ref["S"]):
        L = np.array([ref["lmb"](c.epsilon_dwell, min(x, D)) for x in s])
        a = np.minimum(1 - 2 * np.exp(D) * L**2 * D * ref["nu1"],
                       (0.5 * q - 2 * bi * np.exp(D) * L**2 * (D * ref["nu1"] + 1))
                       / np.linalg.eigvalsh(S)[-1])
        per_mode.append(np.trapezoid(a - c.beta, s))
    assert c.alpha == pytest.approx(min(per_mode), rel=1e-6)
    assert c.alpha > 0
    assert c.xi == pytest.approx((c.beta - math.log(c.mu) / TAU_D + c.alpha / 3) / 2, rel=1e-12)


def test_lambda_monotone(certs):
    b = certs[1, "exact"].bounds
    eps = np.geomspace(1e-14, 10, 50)
    vals = [lam(e, 0.0, b, D) for e in eps]
    assert np.all(np.diff(vals) > 0)
    taus = np.linspace(0, D, 11)
    assert np.all(np.diff([lam(1e-3, t, b, D) for t in taus]) < 0)
    assert lam(0.0, 0.0, b, D) == 0.0


def test_published_departures_are_what_differs(design, certs):
    ex, pub = certs[1, "exact"], certs[1, "published"]
    # departure 2 is invisible here: |B_i .* S_i| = |S_i B_i| for B_i = [0, b]^T
    np.testing.assert_allclose(ex.BS_norm, pub.BS_norm, rtol=1e-12)
    assert ex.mu == pytest.approx(pub.mu, rel=1e-12)
    # departure 4: no division by lambda_max(S_i) -> a larger beta, a smaller tau_d*
    assert pub.beta > ex.beta and pub.tau_d_star < ex.tau_d_star
    # departure 3: with M_K + bar M_B in the quartic the root is the exact one
    b = pub.bounds
    T = min(pub.thresholds)
    c0 = math.exp(b.bar_M_A * D) * (2 * b.M_K * b.bar_M_B * D + b.M_K + b.bar_M_B)
    assert ex.epsilon_star == pytest.approx(T / c0, rel=1e-9)


def test_elementwise_norm_departure_with_general_B():
    A2 = np.array([[[0.0, 1.0], [-1.0, 0.5]], [[0.0, 1.1], [-1.0, 0.4]]])
    B2 = np.array([[[1.0], [1.0]], [[1.0], [1.2]]])
    K2 = np.array([-place_poles(a, b, [-1, -2]).gain_matrix for a, b in zip(A2, B2)])
    pub = certificate_u2(A2, B2, K2, np.eye(2), delay=1, tau_d=1, method="published")
    ex = certificate_u2(A2, B2, K2, np.eye(2), delay=1, tau_d=1, method="exact")
    assert not np.allclose(pub.BS_norm, ex.BS_norm, rtol=1e-3)


# ------------------------------------------------------------------------- certificate


def test_certificate_that_holds():
    K1 = place_gains(A[0], B[0], [-2, -3])
    eps_A = 1e-14
    A2 = np.array([A[0], A[0] + eps_A])
    B2 = np.array([B[0], B[0]])
    K2 = np.array([K1, K1])
    c = certificate_u1(A2, B2, K2, A2.mean(0), B[0], K1, np.eye(2), delay=1, tau_d=200,
                       tau_d_max=400)
    assert c.epsilon < c.epsilon_star and c.epsilon_holds
    assert math.isfinite(c.tau_d_star_design) and c.dwell_holds and c.holds
    assert c.dwell_margin == pytest.approx(200 - c.tau_d_star_design)
    assert "stability certified: yes" in c.summary()
    short = dataclasses.replace(c, tau_d=0.5)
    assert not short.dwell_holds
    assert "FAILS (short by" in short.summary()
    mid = certificate_u1(A2, B2, K2, A2.mean(0), B[0], K1, np.eye(2), delay=1, tau_d=200,
                         epsilon_dwell=c.epsilon)
    assert mid.tau_d_star == pytest.approx(mid.tau_d_star_design, rel=1e-12)


def test_summary_and_dict(certs):
    c = certs[1, "published"]
    text = c.summary()
    assert "Theorem 1" in text and "method='published'" in text
    assert "eps* = 1.96871e-11: FAILS" in text and "tau_d* = 21.000" in text
    assert "bar eps*" in certs[2, "exact"].summary()
    d = c.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["tau_d_star_design"] is None and d["holds"] is False
    assert d["bounds"]["M_K"] == pytest.approx(c.bounds.M_K)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.epsilon = 0.0


# ------------------------------------------------------------------------- errors


def test_certificate_scalar_errors(design):
    K, Ab, Bb, Kb = design
    run = lambda **kw: certificate_u1(A, B, K, Ab, Bb, Kb, Q,  # noqa: E731
                                      **{"delay": D, "tau_d": TAU_D, **kw})
    with pytest.raises(ConfigurationError, match="method: 'fast' is not one of 'exact'"):
        run(method="fast")
    with pytest.raises(ConfigurationError, match=r"delay: -1.0 is not > 0"):
        run(delay=-1)
    with pytest.raises(ConfigurationError, match=r"tau_d: nan is not finite"):
        run(tau_d=float("nan"))
    with pytest.raises(ConfigurationError, match=r"tau_d_max: 0.5 is below tau_d = 0.9"):
        run(tau_d_max=0.5)
    with pytest.raises(ConfigurationError, match=r"epsilon_dwell: 0.0 is not > 0"):
        run(epsilon_dwell=0.0)
    with pytest.raises(ConfigurationError, match="delay: expected a number"):
        run(delay="one")


def test_certificate_matrix_errors(design):
    K, Ab, Bb, Kb = design
    with pytest.raises(DimensionError, match=r"A_bar: 3 rows, expected 2"):
        certificate_u1(A, B, K, np.eye(3), Bb, Kb, Q, delay=D, tau_d=TAU_D)
    with pytest.raises(ConfigurationError, match=r"K_bar: entry \[1, 2\] is inf"):
        certificate_u1(A, B, K, Ab, Bb, [[1.0, np.inf]], Q, delay=D, tau_d=TAU_D)
    with pytest.raises(ConfigurationError, match=r"mode 3: A\[3\] \+ B\[3\] K\[3\] is not Hurwitz"):
        certificate_u2(A, B, [K[0], K[1], -K[2]], Q, delay=D, tau_d=TAU_D)
    with pytest.raises(ConfigurationError, match=r"mode 1: .* not stabilizable"):
        certificate_u2([np.diag([1.0, -1.0])], [[[0.0], [1.0]]], [[[0.0, 0.0]]], np.eye(2),
                       delay=D, tau_d=TAU_D)
    with pytest.raises(ConfigurationError, match=r"Q\[2\] is not positive definite"):
        certificate_u2(A, B, K, [Q[0], -Q[1], Q[2]], delay=D, tau_d=TAU_D)
    with pytest.raises(DimensionError, match=r"B\[2\]: 3 rows, expected 2"):
        certificate_u2(A, [B[0], np.zeros((3, 1)), B[2]], K, Q, delay=D, tau_d=TAU_D)
    with pytest.raises(ConfigurationError, match=r"A\[1\]: entry \[1, 1\] is nan"):
        certificate_u2([np.full((2, 2), np.nan)], B[:1], K[:1], Q[0], delay=D, tau_d=TAU_D)


def test_published_needs_single_input():
    A3 = -np.eye(3)[None]
    B3 = np.eye(3)[:, :2][None]
    K3 = np.zeros((1, 2, 3))
    c = certificate_u2(A3, B3, K3, np.eye(3), delay=1, tau_d=1)
    assert c.epsilon == 0.0
    with pytest.raises(ConfigurationError, match=r"method='published': .* m = 1 .* m = 2"):
        certificate_u2(A3, B3, K3, np.eye(3), delay=1, tau_d=1, method="published")
