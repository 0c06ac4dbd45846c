"""Constants of Theorems 1 and 2 and a :class:`StabilityCertificate` for a design.

Every norm is the induced 2-norm (the paper's choice in Section 4); lambda_min/max are
eigenvalues. Equation numbers follow the paper (see ``docs/architecture.md``):

* epsilon (14), bar epsilon (15);
* M_R = max_i |R_i| for R = A, B, K, H (H_i = A_i + B_i K_i) and
  bar M_R = max{|bar R|, M_R} (Lemma "norm equivalency", Lemma "lemma_w(t)");
* nu_1, nu_2 (Lemma "norm equivalency");
* lambda(eps, tau) = eps e^{(bar M_A + eps) D} max{delta_1(tau), delta_2(eps, tau)} with
  delta_1 = max{1, bar M_B} (M_K (D - tau) + 1),
  delta_2 = 2 M_K bar M_B (D - tau) + eps + M_K + bar M_B (Lemma "lemma_w(t)"), and
  hat lambda, the same with M_A, M_B in place of bar M_A, bar M_B (proof of Theorem 2);
* eps* (75), tau_d* = ln(mu) / beta (76), beta_i (alpha1), mu = kappa_2 / kappa_1,
  alpha, rho = sqrt(2 mu nu_1 nu_2) and xi (proof of Theorem 1), and their barred
  counterparts for Theorem 2.

**Which conditions define eps*.** Lemma "trans_stability" needs, for every mode i,
(a22p) 1 - 2 e^D lambda(eps, 0)^2 D nu_1 > 0 and
(a11p) lambda_min(Q_i) / 2 - 2 b_i e^D lambda(eps, 0)^2 (D nu_1 + 1) > 0 with
b_i = 2 |S_i B_i|^2 / lambda_min(Q_i). Since eps -> lambda(eps, 0) is increasing from 0,
both hold exactly for eps < eps* = bar lambda^{-1}(min{T_a, T_b}) with
T_a = 1 / sqrt(2 e^D D nu_1) and
T_b = min_i lambda_min(Q_i) / (2 |S_i B_i| sqrt(2 e^D (D nu_1 + 1))).
(The second argument printed in (75), min_i lambda_min(Q_i)/|B_i S_i| / sqrt(2 e^D D (nu_1 + 1)),
lacks the factor 1/2 and moves D; the published script uses T_b, as here.)
``method="exact"`` finds eps* by ``brentq`` on log lambda(eps, 0) - log T.

**method="published"** reproduces Section_4_1/epsilon_star.m and barespilon_star.m of the
authors' repository, which depart from the formulas above in five ways:

1. e^{eps D} in lambda(eps, 0) is replaced by 1 + eps D + (eps D)^2 / 2, giving a cubic
   (delta_1 branch) and a quartic (delta_2 branch) for each threshold; eps* is the
   smallest positive real root of the four (each has exactly one positive root by
   Descartes' rule of signs, found here by ``brentq``);
2. |B_i .* S_i| (element-wise product, B_i broadcast along the columns of S_i) replaces
   |S_i B_i| in T_b, b_i and kappa_{1,i}, kappa_{2,i} (equal for B_i = [0, b]^T);
3. the delta_2 branch of the polynomials uses 2 M_K bar M_B D + M_K bar M_B where
   delta_2(0, 0) has 2 M_K bar M_B D + M_K + bar M_B (not listed in the paper's README;
   it is what makes eps* = 1.9687e-11 rather than 1.9855e-11);
4. beta_i is evaluated at 0.9 eps* without the division by lambda_max(S_i) of (alpha1);
5. mu = kappa_2 / kappa_1 as in the paper (with the norms of item 2).

beta, alpha and xi are evaluated at ``epsilon_dwell`` (default 0.9 eps*, the published
choice, for both methods so they compare): since beta decreases with eps, the tau_d*
obtained bounds tau_d*(eps) for every design with eps <= 0.9 eps*. The dwell condition of
a certificate is checked against ``tau_d_star_design``, tau_d* at the design's own eps
(infinite when beta(eps) <= 0, i.e. when eps >= eps*).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq

from controllers import _checks, design
from swdelay.errors import ConfigurationError
from swdelay.validation import Problems, check_modes

__all__ = [
    "NormBounds",
    "StabilityCertificate",
    "certificate_u1",
    "certificate_u2",
    "epsilon",
    "epsilon_bar",
    "epsilon_star",
    "lam",
    "norm_bounds",
    "nu_1",
    "nu_2",
]

METHODS = ("exact", "published")
#: Fraction of eps* at which the published script evaluates beta.
PUBLISHED_DWELL_FRACTION = 0.9


def _n2(M) -> float:
    return float(np.linalg.norm(M, 2))


# ----------------------------------------------------------------------------- (14)-(15)


def epsilon(A, B, K, A_bar, B_bar, K_bar) -> float:
    """epsilon (14): max_i {|A_i - A_bar|, |B_i - B_bar|, |K_i - K_bar|}, induced 2-norm.

    Parameters
    ----------
    A, B, K : ndarray, shapes (p, n, n), (p, n, m), (p, m, n)
    A_bar, B_bar, K_bar : ndarray, shapes (n, n), (n, m), (m, n)
    """
    return max(_n2(R - R_bar) for Rs, R_bar in ((A, A_bar), (B, B_bar), (K, K_bar))
               for R in Rs)


def epsilon_bar(A, B, K) -> float:
    """bar epsilon (15): max_{i,j} {|A_i - A_j|, |B_i - B_j|, |K_i - K_j|}, induced 2-norm."""
    p = len(A)
    return max((_n2(Rs[i] - Rs[j]) for Rs in (A, B, K) for i in range(p) for j in range(p)),
               default=0.0)


# ----------------------------------------------------------------------------- bounds


@dataclass(frozen=True)
class NormBounds:
    """Norm bounds M_R = max_i |R_i| (37) and bar M_R = max{|bar R|, M_R} (57).

    For Theorem 2 (no average matrices) bar_M_A = M_A and bar_M_B = M_B.
    """

    M_A: float
    M_B: float
    M_K: float
    M_H: float
    bar_M_A: float
    bar_M_B: float


def norm_bounds(A, B, K, A_bar=None, B_bar=None) -> NormBounds:
    """Compute :class:`NormBounds`; H_i = A_i + B_i K_i, without A_bar/B_bar bars = M."""
    MA = max(_n2(a) for a in A)
    MB = max(_n2(b) for b in B)
    MK = max(_n2(k) for k in K)
    MH = max(_n2(a + b @ k) for a, b, k in zip(A, B, K))
    bMA = MA if A_bar is None else max(MA, _n2(A_bar))
    bMB = MB if B_bar is None else max(MB, _n2(B_bar))
    return NormBounds(MA, MB, MK, MH, bMA, bMB)


def nu_1(b: NormBounds, delay: float) -> float:
    """nu_1 (nuu1) = max{4 M_K^2 D e^{2 M_H D} + 1, 4 M_K^2 D^2 e^{2 M_H D} M_B^2 + 2}."""
    g = 4 * b.M_K**2 * math.exp(2 * b.M_H * delay)
    return max(g * delay + 1, g * delay**2 * b.M_B**2 + 2)


def nu_2(b: NormBounds, delay: float) -> float:
    """nu_2 (nuu2) = max{4 M_K^2 D e^{2 M_A D} + 1, 4 M_K^2 D^2 e^{2 M_A D} M_B^2 + 2}."""
    g = 4 * b.M_K**2 * math.exp(2 * b.M_A * delay)
    return max(g * delay + 1, g * delay**2 * b.M_B**2 + 2)


def lam(eps: float, tau: float, b: NormBounds, delay: float) -> float:
    """lambda(eps, tau) of (error lambda)-(error delta2).

    lambda = eps e^{(bar M_A + eps) D} max{delta_1(tau), delta_2(eps, tau)}. Pass the
    bounds of Theorem 2 (bar M = M) to get hat lambda (error lambdaHAT).
    """
    d1 = max(1.0, b.bar_M_B) * (b.M_K * (delay - tau) + 1)
    d2 = 2 * b.M_K * b.bar_M_B * (delay - tau) + eps + b.M_K + b.bar_M_B
    return eps * math.exp((b.bar_M_A + eps) * delay) * max(d1, d2)


def _log_lam0(log_eps: float, b: NormBounds, delay: float) -> float:
    """log lambda(e^s, 0), monotone increasing in s and free of under/overflow."""
    eps = math.exp(log_eps)
    d1 = max(1.0, b.bar_M_B) * (b.M_K * delay + 1)
    d2 = 2 * b.M_K * b.bar_M_B * delay + eps + b.M_K + b.bar_M_B
    return log_eps + (b.bar_M_A + eps) * delay + math.log(max(d1, d2))


# ----------------------------------------------------------------------------- eps*


def thresholds(nu1: float, lmin_Q, BS, delay: float) -> tuple[float, float]:
    """(T_a, T_b): lambda(eps, 0) < T_a is (a22p), lambda(eps, 0) < T_b is (a11p) for all i."""
    Ta = 1 / math.sqrt(2 * math.exp(delay) * delay * nu1)
    Tb = min(q / s for q, s in zip(lmin_Q, BS)) / (
        2 * math.sqrt(2 * math.exp(delay) * (delay * nu1 + 1)))
    return Ta, Tb


def _invert_exact(T: float, b: NormBounds, delay: float) -> float:
    """bar lambda^{-1}(T) by brentq on log lambda(e^s, 0) = log T."""
    c0 = math.exp(b.bar_M_A * delay) * max(max(1.0, b.bar_M_B) * (b.M_K * delay + 1),
                                           2 * b.M_K * b.bar_M_B * delay + b.M_K + b.bar_M_B)
    hi = math.log(T / c0)  # lambda(eps, 0) >= c0 eps, so the root is <= T / c0
    lo = hi - 1.0
    while _log_lam0(lo, b, delay) >= math.log(T):
        lo -= 2 * (hi - lo)
    f = lambda s: _log_lam0(s, b, delay) - math.log(T)  # noqa: E731
    return math.exp(brentq(f, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=500))


def _published_polynomials(T: float, b: NormBounds, delay: float) -> list[np.ndarray]:
    """The script's cubic (delta_1) and quartic (delta_2) in eps, e^{eps D} ~ 1 + x + x^2/2."""
    D, e = delay, math.exp(b.bar_M_A * delay)
    d1 = max(1.0, b.bar_M_B) * (b.M_K * D + 1)
    T5 = 2 * b.M_K * b.bar_M_B * D + b.M_K * b.bar_M_B  # departure 3: product M_K bar M_B
    taylor = np.array([D**2 / 2, D, 1.0])  # 1 + eps D + (eps D)^2 / 2, highest power first
    cubic = np.polysub(np.polymul(taylor, [1.0, 0.0]), [T / (e * d1)])
    quartic = np.polysub(e * np.polymul(taylor, [1.0, T5, 0.0]), [T])
    return [cubic, quartic]


def _positive_root(poly: np.ndarray) -> float:
    """The single positive root of a polynomial with one sign change (Descartes)."""
    f = lambda x: float(np.polyval(poly, x))  # noqa: E731
    hi = 1.0
    while f(hi) <= 0:
        hi *= 2
    return brentq(f, 0.0, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=1000)


def epsilon_star(b: NormBounds, nu1: float, lmin_Q, BS, delay: float,
                 method: str = "exact") -> float:
    """eps* (75) as defined by (a11p), (a22p); see the module docstring.

    Parameters
    ----------
    b : NormBounds
        Bounds of Theorem 1 (with bars) or Theorem 2 (bar M = M, giving bar eps*).
    nu1 : float
    lmin_Q : sequence of float
        lambda_min(Q_i).
    BS : sequence of float
        |S_i B_i| (exact) or |B_i .* S_i| (published).
    delay : float
    method : {"exact", "published"}
    """
    Ta, Tb = thresholds(nu1, lmin_Q, BS, delay)
    if method == "exact":
        return _invert_exact(min(Ta, Tb), b, delay)
    return min(_positive_root(p) for T in (Tb, Ta) for p in _published_polynomials(T, b, delay))


# ----------------------------------------------------------------------------- dwell


def _a_i(lmb: float, nu1: float, lminQ, bi, lmaxS, delay: float, method: str) -> np.ndarray:
    """a_{i,k} of (alpha) for the given lambda value, one entry per mode."""
    e = math.exp(delay)
    first = 1 - 2 * e * lmb**2 * delay * nu1
    second = 0.5 * lminQ - 2 * bi * e * lmb**2 * (delay * nu1 + 1)
    if method == "exact":
        second = second / lmaxS  # departure 4: the script omits this division
    return np.minimum(first, second)


def _alpha(eps, beta, b, nu1, lminQ, bi, lmaxS, delay, tau_d, method) -> float:
    """alpha (all alpha): min_i int_0^{tau_d} (a_i(min(s, D)) - beta) ds, the same for all k."""
    def integrand(s, i):
        lmb = lam(eps, min(s, delay), b, delay)
        return _a_i(lmb, nu1, lminQ, bi, lmaxS, delay, method)[i] - beta
    return min(quad(integrand, 0.0, tau_d, args=(i,), limit=200)[0] for i in range(len(bi)))


# ----------------------------------------------------------------------------- certificate


@dataclass(frozen=True)
class StabilityCertificate:
    """The constants of Theorem 1 (U1) or 2 (U2) for one design, and what they imply.

    Attributes
    ----------
    theorem : int
        1 (U1, average predictor) or 2 (U2, averaging of predictors).
    method : str
        ``"exact"`` (the paper's formulas) or ``"published"`` (the script's).
    delay, tau_d, tau_d_max : float
        D, the design's minimum dwell time and the maximum dwell time (None: unknown,
        then xi omits the alpha / bar tau_d term, a lower bound).
    bounds : NormBounds
    nu_1, nu_2 : float
    epsilon, epsilon_star : float
        epsilon (14) and eps* (75) for Theorem 1; bar epsilon (15) and bar eps* for 2.
    thresholds : tuple of float
        (T_a, T_b) of the module docstring.
    lambda_min_Q, lambda_min_S, lambda_max_S, BS_norm, b : tuple of float
        Per mode: lambda_min(Q_i), lambda_min/max(S_i), |S_i B_i| (or |B_i .* S_i|) and
        b_i = 2 |S_i B_i|^2 / lambda_min(Q_i).
    kappa_1, kappa_2, mu : float
        (k1), (k2), mu = kappa_2 / kappa_1 (const_mu).
    epsilon_dwell : float
        The eps at which beta, alpha, tau_d*, xi are evaluated.
    beta_i : tuple of float
    beta, alpha, tau_d_star, rho, xi : float
        (bita), (all alpha), (76), (rhoxi) at epsilon_dwell (xi with the design's tau_d).
    beta_design, tau_d_star_design : float
        beta and tau_d* at the design's own epsilon (tau_d* = inf when beta <= 0).
    epsilon_holds, dwell_holds, holds : bool
        eps < eps*, tau_d > tau_d_star_design, and both.
    epsilon_margin, dwell_margin : float
        eps* - eps and tau_d - tau_d_star_design (negative by how much a condition fails).
    """

    theorem: int
    method: str
    delay: float
    tau_d: float
    tau_d_max: float | None
    bounds: NormBounds
    nu_1: float
    nu_2: float
    epsilon: float
    epsilon_star: float
    thresholds: tuple[float, float]
    lambda_min_Q: tuple[float, ...]
    lambda_min_S: tuple[float, ...]
    lambda_max_S: tuple[float, ...]
    BS_norm: tuple[float, ...]
    b: tuple[float, ...]
    kappa_1: float
    kappa_2: float
    mu: float
    epsilon_dwell: float
    beta_i: tuple[float, ...]
    beta: float
    alpha: float
    tau_d_star: float
    rho: float
    xi: float
    beta_design: float
    tau_d_star_design: float

    @property
    def epsilon_holds(self) -> bool:
        return self.epsilon < self.epsilon_star

    @property
    def dwell_holds(self) -> bool:
        return self.tau_d > self.tau_d_star_design

    @property
    def holds(self) -> bool:
        return self.epsilon_holds and self.dwell_holds

    @property
    def epsilon_margin(self) -> float:
        return self.epsilon_star - self.epsilon

    @property
    def dwell_margin(self) -> float:
        return self.tau_d - self.tau_d_star_design

    def summary(self) -> str:
        """A readable multi-line account of the constants and the two conditions."""
        bar = "" if self.theorem == 1 else "bar "
        law = "U1 (average predictor)" if self.theorem == 1 else "U2 (averaging predictors)"
        b = self.bounds
        ok = {True: "holds", False: "FAILS"}
        lines = [
            f"Theorem {self.theorem}, {law}, method={self.method!r}, D={self.delay:g}, "
            f"tau_d={self.tau_d:g}",
            f"  M_A={b.M_A:.6g} M_B={b.M_B:.6g} M_K={b.M_K:.6g} M_H={b.M_H:.6g} "
            f"bar M_A={b.bar_M_A:.6g} bar M_B={b.bar_M_B:.6g}",
            f"  nu_1={self.nu_1:.6g} nu_2={self.nu_2:.6g} mu={self.mu:.6g} rho={self.rho:.6g}",
            f"  {bar}epsilon = {self.epsilon:.6g} < {bar}eps* = {self.epsilon_star:.6g}: "
            f"{ok[self.epsilon_holds]}"
            + ("" if self.epsilon_holds else
               f" (exceeds it by {-self.epsilon_margin:.6g}, "
               f"a factor {self.epsilon / self.epsilon_star:.4g})"),
            f"  at eps = {self.epsilon_dwell:.6g}: beta={self.beta:.6g} alpha={self.alpha:.6g} "
            f"{bar}tau_d* = {self.tau_d_star:.6g} xi={self.xi:.6g}",
            f"  tau_d = {self.tau_d:g} > {bar}tau_d* at the design's eps = "
            f"{self.tau_d_star_design:.6g}: {ok[self.dwell_holds]}"
            + ("" if self.dwell_holds else
               f" (short by {-self.dwell_margin:.6g})" if math.isfinite(self.dwell_margin)
               else " (no finite bound: beta <= 0 at the design's eps)"),
            f"  stability certified: {'yes' if self.holds else 'no'}",
        ]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """Plain dict for JSON: tuples become lists, non-finite floats become None."""
        def clean(v):
            if isinstance(v, float):
                return v if math.isfinite(v) else None
            if isinstance(v, (list, tuple)):
                return [clean(x) for x in v]
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v
        out = clean(dataclasses.asdict(self))
        for name in ("epsilon_holds", "dwell_holds", "holds", "epsilon_margin", "dwell_margin"):
            out[name] = clean(getattr(self, name))
        return out


def _validate_scalars(delay, tau_d, tau_d_max, method, epsilon_dwell) -> tuple:
    problems = Problems()
    D = problems.positive(delay, "delay")
    td = problems.positive(tau_d, "tau_d")
    tdm = None if tau_d_max is None else problems.positive(tau_d_max, "tau_d_max")
    if td is not None and tdm is not None and tdm < td:
        problems.add(f"tau_d_max: {_checks.shown(tdm)} is below tau_d = {_checks.shown(td)}")
    if method not in METHODS:
        problems.add(f"method: {method!r} is not one of {', '.join(map(repr, METHODS))}")
    ed = None if epsilon_dwell is None else problems.positive(epsilon_dwell, "epsilon_dwell")
    problems.raise_if_any()
    return D, td, tdm, ed


def _mode_data(A, B, K, Q, method):
    """Validated stacks, S_i (13) and the per-mode quantities both theorems share."""
    As, Bs = check_modes(A, B)
    p, n, m = Bs.shape
    Ks = design._stacked_gains(K, p, m, n, single=False)
    design._require_pbh(As, Bs, only_unstable=True)
    S = design.lyapunov_matrices(As, Bs, Ks, Q)
    Qs = design._stacked_square(Q, p, n, "Q")
    if method == "published" and m not in (1, n):
        raise ConfigurationError(f"method='published': B_i .* S_i needs m = 1 (or m = n) "
                                 f"inputs; got m = {m}")
    BS = [_n2(b * s) if method == "published" else _n2(s @ b) for b, s in zip(Bs, S)]
    lminQ = np.array([np.min(np.linalg.eigvalsh(q)) for q in Qs])
    eigS = [np.linalg.eigvalsh(s) for s in S]
    return As, Bs, Ks, np.array(BS), lminQ, np.array([e[0] for e in eigS]), \
        np.array([e[-1] for e in eigS])


def _certificate(theorem, eps, bounds, data, *, delay, tau_d, tau_d_max, method, eps_dwell):
    """Assemble the certificate from eps, the bounds and the per-mode data."""
    BS, lminQ, lminS, lmaxS = data
    nu1, nu2 = nu_1(bounds, delay), nu_2(bounds, delay)
    eps_star = epsilon_star(bounds, nu1, lminQ, BS, delay, method)
    bi = 2 * BS**2 / lminQ
    kappa1 = float(np.min(np.minimum(lminS, bi)))
    kappa2 = float(np.max(np.maximum(lmaxS, bi * math.exp(delay))))
    mu = kappa2 / kappa1
    e_dw = PUBLISHED_DWELL_FRACTION * eps_star if eps_dwell is None else eps_dwell

    def beta_at(e):
        return _a_i(lam(e, 0.0, bounds, delay), nu1, lminQ, bi, lmaxS, delay, method)

    beta_i = beta_at(e_dw)
    beta = float(np.min(beta_i))
    alpha = _alpha(e_dw, beta, bounds, nu1, lminQ, bi, lmaxS, delay, tau_d, method)
    alpha_term = 0.0 if tau_d_max is None else alpha / tau_d_max
    beta_design = float(np.min(beta_at(eps)))
    return StabilityCertificate(
        theorem=theorem, method=method, delay=delay, tau_d=tau_d, tau_d_max=tau_d_max,
        bounds=bounds, nu_1=nu1, nu_2=nu2, epsilon=eps, epsilon_star=eps_star,
        thresholds=thresholds(nu1, lminQ, BS, delay),
        lambda_min_Q=tuple(map(float, lminQ)), lambda_min_S=tuple(map(float, lminS)),
        lambda_max_S=tuple(map(float, lmaxS)), BS_norm=tuple(map(float, BS)),
        b=tuple(map(float, bi)), kappa_1=kappa1, kappa_2=kappa2, mu=mu,
        epsilon_dwell=e_dw, beta_i=tuple(map(float, beta_i)), beta=beta, alpha=alpha,
        tau_d_star=math.log(mu) / beta if beta > 0 else math.inf,
        rho=math.sqrt(2 * mu * nu1 * nu2),
        xi=(beta - math.log(mu) / tau_d + alpha_term) / 2,
        beta_design=beta_design,
        tau_d_star_design=math.log(mu) / beta_design if beta_design > 0 else math.inf,
    )


def certificate_u1(A, B, K, A_bar, B_bar, K_bar, Q, *, delay, tau_d, tau_d_max=None,
                   method: str = "exact", epsilon_dwell=None) -> StabilityCertificate:
    """Theorem 1 certificate for U1 (3)-(7) with average matrices (A_bar, B_bar, K_bar).

    Parameters
    ----------
    A, B, K : array_like, shapes (p, n, n), (p, n, m), (p, m, n)
        Modes and mode gains (u = +K x; every A_i + B_i K_i Hurwitz).
    A_bar, B_bar, K_bar : array_like, shapes (n, n), (n, m), (m, n)
    Q : array_like, shape (n, n) or (p, n, n)
        Q_i = Q_i^T > 0 of (13); S_i are computed by
        :func:`controllers.design.lyapunov_matrices`.
    delay : float
        D > 0.
    tau_d : float
        The design's minimum dwell time (2).
    tau_d_max : float, optional
        bar tau_d of (2), used only in xi.
    method : {"exact", "published"}
        See the module docstring.
    epsilon_dwell : float, optional
        eps at which beta, alpha, tau_d* and xi are evaluated; default 0.9 eps*.

    Returns
    -------
    StabilityCertificate

    Raises
    ------
    DimensionError, ConfigurationError
        Bad shapes, non-finite entries, a non-stabilizable pair (PBH), a non-Hurwitz
        A_i + B_i K_i, a bad Q_i, delay or tau_d not > 0, an unknown method.
    """
    D, td, tdm, ed = _validate_scalars(delay, tau_d, tau_d_max, method, epsilon_dwell)
    As, Bs, Ks, *data = _mode_data(A, B, K, Q, method)
    p, n, m = Bs.shape
    problems = Problems()
    Ab = problems.array(A_bar, "A_bar", 2, (n, n))
    Bb = problems.array(np.reshape(B_bar, (n, 1)) if np.ndim(B_bar) == 1 and m == 1
                        else B_bar, "B_bar", 2, (n, m))
    Kb = problems.array(K_bar, "K_bar", 2, (m, n))
    problems.raise_if_any()
    eps = epsilon(As, Bs, Ks, Ab, Bb, Kb)
    return _certificate(1, eps, norm_bounds(As, Bs, Ks, Ab, Bb), data, delay=D, tau_d=td,
                        tau_d_max=tdm, method=method, eps_dwell=ed)


def certificate_u2(A, B, K, Q, *, delay, tau_d, tau_d_max=None, method: str = "exact",
                   epsilon_dwell=None) -> StabilityCertificate:
    """Theorem 2 certificate for U2 (10)-(12): bar eps (15), bar eps*, bar tau_d*.

    Same as :func:`certificate_u1` with hat lambda (bounds M_A, M_B without bars) and
    bar epsilon; the returned ``epsilon``/``epsilon_star``/``tau_d_star`` fields hold the
    barred quantities.
    """
    D, td, tdm, ed = _validate_scalars(delay, tau_d, tau_d_max, method, epsilon_dwell)
    As, Bs, Ks, *data = _mode_data(A, B, K, Q, method)
    return _certificate(2, epsilon_bar(As, Bs, Ks), norm_bounds(As, Bs, Ks), data, delay=D,
                        tau_d=td, tau_d_max=tdm, method=method, eps_dwell=ed)
