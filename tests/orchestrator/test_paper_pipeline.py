"""The paper scenario end to end through the plant FMU.

- Exact integrator + ``discretization="exact"``: equal to an independent NumPy sampled-data
  simulation (exact ZOH plant by ``scipy.linalg.expm``, the control laws of
  docs/architecture.md written out here) to 1e-9.
- Compat (Euler plant + ``discretization="compat"``): J by the trapezoid rule within 0.5 %
  of Table 1.
"""

import numpy as np
import pytest
from oracles import zoh
from scipy.linalg import expm

from orchestrator.simulate import simulate

CASES = [("U1", True), ("U1", False), ("U2", True), ("U2", False), ("exact", True)]


class Reference:
    """Sampled-data closed loop of the paper, written independently of controllers/."""

    def __init__(self, scenario):
        self.A, self.B = scenario.plant.A, scenario.plant.B
        self.K = scenario.gains()
        self.A_bar, self.B_bar, self.K_bar = scenario.averages(self.K)
        self.h = scenario.simulation.h
        self.N = round(scenario.plant.D / self.h)
        self.n_d = round(scenario.signal_config.tau_d / self.h)
        self.steps = scenario.simulation.n_steps
        self.signal = scenario.signal()
        self.x0 = np.array(scenario.plant.x0)
        p, N = len(self.A), self.N
        self.zoh = [zoh(a, b, self.h) for a, b in zip(self.A, self.B)]
        # E[i][l] = e^{A_i l h}, C[i][l] = e^{A_i l h} Gamma_i(h), l = 0..N
        self.E = np.array([[expm(self.A[i] * l * self.h) for l in range(N + 1)]
                           for i in range(p)])
        self.C = np.einsum("ilrc,icm->ilrm", self.E, np.array([g for _, g in self.zoh]))
        _, g_bar = zoh(self.A_bar, self.B_bar, self.h)
        self.E_bar = np.array([expm(self.A_bar * l * self.h) for l in range(N + 1)])
        self.C_bar = self.E_bar @ g_bar

    def u_at(self, u, j):
        return u[j] if j >= 0 else np.zeros(u.shape[1])

    def window(self, C, u, lo, hi, end):
        """sum_{j=lo}^{hi} C[end - j] u_j, with u_j = 0 for j < 0."""
        j = np.arange(max(lo, 0), hi + 1)
        if len(j) == 0:
            return np.zeros(C.shape[1])
        return np.einsum("jrm,jm->r", C[end - j], u[j])

    def run(self, law, use_dwell):
        h, N, K = self.h, self.N, self.steps
        sig = self.signal.modes_on_grid(h, K + N + 1)
        x = np.zeros((K + 1, 2))
        u = np.zeros((K + 1, 1))
        tau = np.zeros(K + 1)
        x[0] = self.x0
        last = 0
        for k in range(K + 1):
            if k > 0 and sig[k] != sig[k - 1]:
                last = k
            n_tau = max(0, last + self.n_d - k) if use_dwell else 0
            tau[k] = n_tau * h
            u[k] = self.control(law, k, x[k], u, sig, last, n_tau)
            if k < K:
                Phi, Gam = self.zoh[sig[k] - 1]
                x[k + 1] = Phi @ x[k] + Gam @ self.u_at(u, k - N)
        return x, u, tau

    def control(self, law, k, xk, u, sig, last, n_tau):
        N = self.N
        if law == "exact":
            # (18) segment by segment: on steps a..b-1 of mode i,
            # P_b = e^{A_i (b-a) h} P_a + sum_{s=a}^{b-1} e^{A_i (b-1-s) h} Gamma_i u_{s-N}
            P, a = xk.copy(), k
            while a < k + N:
                b = a + 1
                while b < k + N and sig[b] == sig[a]:
                    b += 1
                i = sig[a] - 1
                P = self.E[i][b - a] @ P + self.window(self.C[i], u, a - N, b - 1 - N,
                                                       b - 1 - N)
                a = b
            return self.K[sig[k + N] - 1] @ P
        s = sig[last] - 1
        # (7): X(t + tau) = e^{A_s tau} x_k + sum_{j=k-N}^{k-N+n_tau-1} C_s[k-N+n_tau-1-j] u_j
        X = self.E[s][n_tau] @ xk + self.window(self.C[s], u, k - N, k - N + n_tau - 1,
                                                k - N + n_tau - 1)
        if law == "U1":                                  # (4)
            P = self.E_bar[N - n_tau] @ X + self.window(self.C_bar, u, k - N + n_tau, k - 1,
                                                        k - 1)
            return self.K_bar @ P
        total = np.zeros(1)                              # (11)-(12)
        for i in range(len(self.A)):
            P_i = self.E[i][N - n_tau] @ X + self.window(self.C[i], u, k - N + n_tau, k - 1,
                                                         k - 1)
            total += self.K[i] @ P_i
        return total / len(self.A)


@pytest.fixture(scope="module")
def reference(paper):
    return Reference(paper)


@pytest.mark.slow
@pytest.mark.parametrize("law, dwell", CASES)
def test_exact_pipeline_equals_independent_numpy_simulation(paper, paper_sim, reference,
                                                            law, dwell):
    res = simulate(paper, controller=law, use_dwell_time=dwell, cosim=paper_sim)
    assert res.status == "ok"
    x, u, tau = reference.run(law, dwell)
    np.testing.assert_allclose(res.x, x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.u, u, rtol=0, atol=1e-9)
    if law != "exact":
        np.testing.assert_allclose(res.df["tau"].to_numpy(), tau, atol=1e-12)


TABLE_1 = {("U1", True): 368.0, ("U1", False): 834.0, ("U2", True): 383.0,
           ("U2", False): 781.0, ("exact", True): 232.0}


def _compat(paper, paper_sim, law, dwell):
    return simulate(paper, {"simulation.integrator": "euler",
                            "controller.discretization": "compat"},
                    controller=law, use_dwell_time=dwell, cosim=paper_sim)


@pytest.mark.parametrize("law, dwell", list(TABLE_1))
def test_compat_mode_reproduces_table_1(paper, paper_sim, law, dwell):
    """All five rows, U2 without dwell included: the script sets X(t + tau) = X(t)."""
    res = _compat(paper, paper_sim, law, dwell)
    assert res.status == "ok"
    J = res.cost("trapezoid")
    assert J == pytest.approx(TABLE_1[law, dwell], rel=5e-3), J


@pytest.mark.parametrize("law, dwell", list(TABLE_1))
def test_compat_pipeline_equals_the_published_algorithm(paper, paper_sim, law, dwell):
    """Euler FMU + compat controllers == orchestrator.published (no FMU, no controllers)."""
    from orchestrator.published import simulate_published

    res = _compat(paper, paper_sim, law, dwell)
    h, T = paper.simulation.h, paper.simulation.T
    sigma = paper.signal().modes_on_grid(h, int(round((T + 2 * paper.plant.D) / h)) + 2)
    A_bar, B_bar, K_bar = paper.averages()
    ref = simulate_published(np.asarray(paper.plant_spec().A), np.asarray(paper.plant_spec().B),
                             paper.gains(), sigma, controller=law, D=paper.plant.D, h=h, T=T,
                             tau_d=paper.signal_config.tau_d, x0=paper.plant.x0,
                             use_dwell_time=dwell, A_bar=A_bar, B_bar=B_bar, K_bar=K_bar)
    scale = np.max(np.abs(ref.x))
    np.testing.assert_allclose(res.x, ref.x, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(res.u[:-1], ref.u, rtol=0, atol=1e-9 * np.max(np.abs(ref.u)))
    assert res.cost("trapezoid") == pytest.approx(ref.cost(), rel=1e-9)


def test_exact_and_trapezoid_costs_agree_for_the_exact_plant(paper, paper_sim):
    res = simulate(paper, cosim=paper_sim)
    assert res.cost() == pytest.approx(res.cost("trapezoid"), rel=1e-4)
    assert res.attrs["scenario"]["controller"]["type"] == "U1"
    assert res.attrs["signal"]["instants"][1] == 1.826
