"""The NumPy transcription of the published algorithm reproduces the paper's Table 1."""

import numpy as np
import pytest
from scipy.linalg import expm

from orchestrator.published import PublishedRun, simulate_published

A = np.array([[[1, 1], [1, 2]], [[0.97, 1.15], [1.06, 2.09]], [[1.08, 1.2], [1.14, 2.13]]])
B = np.array([[[0], [1]], [[0], [1.05]], [[0], [1.1]]])
# Pole placement at {-2, -3}, u = +K x (closed forms for this companion-like structure).
K = np.array([[[-13.0, -8.0]], [[-10.77424431, -7.67619048]], [[-10.55636364, -7.46363636]]])
A_BAR = np.array([[1.0280, 1.1077], [1.0837, 2.0562]])
B_BAR = np.array([[0.0], [1.05]])
K_BAR = np.array([[-11.7782, -7.7318]])
INSTANTS = [0.0, 1.826, 3.540, 4.829, 6.312, 8.033, 9.330, 11.820, 14.173]
MODES = [1, 3, 2, 3, 1, 2, 1, 2, 1]


def paper_sigma(h=1e-3, horizon=16.0):
    """Mode at each grid point of the paper's signal (switching instants on the grid)."""
    sigma = np.zeros(int(round(horizon / h)), dtype=int)
    for t, mode in zip(INSTANTS, MODES):
        sigma[int(round(t / h)):] = mode
    return sigma


def run(controller, dwell=True, **kw):
    return simulate_published(A, B, K, paper_sigma(), controller=controller, D=1.0, h=1e-3,
                              T=10.0, tau_d=0.9, x0=[1.0, -1.0], use_dwell_time=dwell,
                              A_bar=A_BAR, B_bar=B_BAR, K_bar=K_BAR, **kw)


@pytest.mark.parametrize(("controller", "dwell", "paper_J"), [
    ("U1", True, 368.0), ("U1", False, 834.0), ("U2", True, 383.0), ("U2", False, 781.0),
    ("exact", True, 232.0),
])
def test_table1_within_half_percent(controller, dwell, paper_J):
    J = run(controller, dwell).cost()
    assert J == pytest.approx(paper_J, rel=5e-3)


def test_gains_are_the_pole_placement_gains():
    for Ai, Bi, Ki in zip(A, B, K):
        poles = np.sort(np.linalg.eigvals(Ai + Bi @ Ki).real)
        np.testing.assert_allclose(poles, [-3.0, -2.0], atol=1e-6)


def test_plant_is_forward_euler_with_delay():
    """x_{k+1} = x_k + h (A x_k + B u_{k-N}) with u_j = 0 for j < 0."""
    r = run("U1")
    sigma, h, N = paper_sigma(), 1e-3, 1000
    for k in (0, 999, 1000, 1826, 5000, 9999):
        s = sigma[k] - 1
        applied = r.u[k - N] if k >= N else np.zeros(1)
        expected = r.x[k] + h * (A[s] @ r.x[k] + B[s] @ applied)
        np.testing.assert_allclose(r.x[k + 1], expected, rtol=0, atol=1e-13)


def test_first_control_is_the_open_loop_prediction():
    """At t = 0 the history is zero: U1 = K_bar e^{A_bar (D - tau)} e^{A_1 tau} x0 (left rule)."""
    r = run("U1")
    h, n_tau = 1e-3, 900
    xt = np.linalg.matrix_power(expm(A[0] * h), n_tau) @ np.array([1.0, -1.0])
    expected = K_BAR @ np.linalg.matrix_power(expm(A_BAR * h), 1000 - n_tau) @ xt
    np.testing.assert_allclose(r.u[0], expected, rtol=1e-12)


def test_cost_is_the_trapezoid_rule_with_shifted_controls():
    x = np.array([[1.0], [2.0], [3.0]])
    u = np.array([[4.0], [5.0]])
    # integrand: |x_k|^2 + |u_{k-1}|^2 = [1, 4+16, 9+25]
    assert PublishedRun(x=x, u=u, h=0.5).cost() == pytest.approx(0.5 * (1 / 2 + 20 + 34 / 2))


def test_unknown_controller_is_rejected():
    with pytest.raises(ValueError, match="controller: 'U3' is not one of"):
        run("U3")


def test_u1_needs_average_matrices():
    with pytest.raises(ValueError, match="U1 needs A_bar"):
        simulate_published(A, B, K, paper_sigma(), controller="U1", D=1.0, h=1e-3, T=0.01,
                           tau_d=0.9, x0=[1.0, -1.0])
