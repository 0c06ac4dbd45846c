"""The adapter reads the controllers' tables; checked against the formulas from zoh."""

import numpy as np
import pytest

import controllers as predictors
from orchestrator.stability.build import scenario_law, scenario_matrices
from orchestrator.stability.laws import law_of
from swdelay.errors import ConfigurationError
from swdelay.linalg import zoh

# the paper's signal is snapped to the coarse test grid whenever the scenario is re-validated
pytestmark = pytest.mark.filterwarnings("ignore:snapped:UserWarning")



def test_u1_tables_are_the_formulas_of_eq_4_and_7(paper):
    h = 0.05
    m = scenario_matrices(paper)
    law = scenario_law(paper, "U1", h, tau_d=0.5)
    N, n_top = law.N, law.n_top
    assert (N, n_top, law.n_d, law.shift) == (20, 10, 10, 0)
    Eb, Gb = zoh(m["A_bar"], m["B_bar"], h)
    for lam in (1, 7, N):
        want = m["K_bar"] @ np.linalg.matrix_power(Eb, lam - 1) @ Gb
        assert np.allclose(law.c[lam], want, rtol=1e-12, atol=1e-14)
    for nt in (0, 3, n_top):
        want = m["K_bar"] @ np.linalg.matrix_power(Eb, N - nt)
        assert np.allclose(law.M[nt], want, rtol=1e-12)
    E1, G1 = zoh(m["A"][1], m["B"][1], h)
    assert np.allclose(law.C[1, 4], np.linalg.matrix_power(E1, 4) @ G1, rtol=1e-12)


def test_u2_frozen_step_averages_the_mode_predictors(paper):
    h = 0.05
    m = scenario_matrices(paper)
    law = scenario_law(paper, "U2", h)
    step = law.step(0, 2)
    want_G = sum(m["K"][i] @ np.linalg.matrix_power(zoh(m["A"][i], m["B"][i], h)[0], law.N)
                 for i in range(3)) / 3
    assert np.allclose(step.G, want_G, rtol=1e-12)
    assert step.a.shape == (law.N, 1, 1)


def test_published_history_moves_the_coefficients_by_the_shift(paper):
    h = 0.05
    own = scenario_law(paper, "U1", h)
    pub = scenario_law(paper, "U1", h, history="published", true_delay=1.1)
    assert pub.shift == 2 and pub.lags == own.N + 2
    a_own, a_pub = own.step(0, 0).a, pub.step(0, 0).a
    assert np.array_equal(a_pub[2:], a_own) and not a_pub[:2].any()


def test_with_dwell_needs_tables(paper):
    law = scenario_law(paper, "U1", 0.05, tau_d=0.5)
    with pytest.raises(ConfigurationError, match="needs tables up to n_tau = 20"):
        law.with_dwell(30)


def test_unsupported_controllers_are_named(paper):
    A, B, K = paper.plant.A, paper.plant.B, paper.gains()
    with pytest.raises(ConfigurationError, match="StateFeedback is not supported"):
        law_of(predictors.StateFeedback(A, B, K, h=0.05))
    compat = predictors.AveragingPredictor(A, B, K, delay=1.0, h=0.05, tau_d=0.9,
                                           discretization="compat")
    with pytest.raises(ConfigurationError, match="discretization 'compat' is not supported"):
        law_of(compat)
    with pytest.raises(ConfigurationError, match="controller 'U3'"):
        scenario_law(paper, "U3", 0.05)
