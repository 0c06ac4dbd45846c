"""Frozen modes against independent oracles: closed forms, dense eigenvalues, the h -> 0 limit."""

import numpy as np
import pytest

from orchestrator.stability import frozen
from orchestrator.stability.build import scenario_law, scenario_matrices
from orchestrator.stability.lifted import LiftedPlant
from swdelay.linalg import zoh

# the paper's signal is snapped to the coarse test grid whenever the scenario is re-validated
pytestmark = pytest.mark.filterwarnings("ignore:snapped:UserWarning")



def _plant(paper, h, D=1.0):
    return LiftedPlant.from_modes(paper.plant.A, paper.plant.B, D, h)


@pytest.mark.parametrize("mode", [0, 1, 2])
def test_exact_predictor_frozen_spectrum_is_the_designed_closed_loop(paper, mode):
    # with D = D_c the exact predictor's lifted loop has the spectrum of
    # Phi_s + Gamma_s K_s plus zeros (finite spectrum assignment)
    h = 0.02
    K = scenario_matrices(paper)["K"]
    E, G = zoh(paper.plant.A[mode], paper.plant.B[mode], h)
    want = np.max(np.abs(np.linalg.eigvals(E + G @ K[mode])))
    got = frozen.frozen_mode(scenario_law(paper, "exact", h), _plant(paper, h), mode)
    assert got.rho == pytest.approx(want, rel=1e-12)


def test_exact_predictor_rate_tends_to_slowest_designed_pole(paper):
    # oracle: the paper's design places the poles of A_i + B_i K_i at {-2, -3}; the sampled
    # rate is -2 + O(h), so Richardson extrapolation of two steps lands on -2
    rates = {}
    for h in (0.02, 0.01, 0.005):
        fm = frozen.frozen_mode(scenario_law(paper, "exact", h), _plant(paper, h), 0)
        rates[h] = fm.rate
    errs = [abs(rates[h] + 2.0) for h in (0.02, 0.01, 0.005)]
    assert errs[0] > errs[1] > errs[2]
    assert 1.6 < errs[1] / errs[2] < 2.2                 # about first order in h
    # Richardson extrapolation of the O(h) error, second-order accurate
    r1 = 2 * rates[0.01] - rates[0.02]
    r2 = 2 * rates[0.005] - rates[0.01]
    assert abs(r2 + 2.0) < abs(r1 + 2.0) < 0.1
    assert r2 == pytest.approx(-2.0, abs=0.02)


@pytest.mark.parametrize("kind, mode", [("U1", 0), ("U2", 0), ("U2", 1), ("exact", 2)])
def test_arpack_on_the_power_operator_matches_dense_eigenvalues(paper, kind, mode):
    h = 2e-3                                             # 502 lifted states: ARPACK path
    T = frozen.frozen_matrix(scenario_law(paper, kind, h), _plant(paper, h), mode)
    assert T.shape[0] >= frozen.DENSE_BELOW
    rho, _ = frozen.spectral_radius(T, h)
    dense = np.max(np.abs(np.linalg.eigvals(T.toarray())))
    assert rho == pytest.approx(dense, rel=1e-10)


def test_first_look_of_the_issue_is_reproduced(paper):
    # the issue's dense first look at h = 2e-3 (regression pin, not an oracle)
    h = 2e-3
    rho = {k: frozen.frozen_mode(scenario_law(paper, k, h), _plant(paper, h), 0).rho
           for k in ("U1", "U2")}
    assert rho["U1"] == pytest.approx(1.00027, abs=1e-5)
    assert rho["U2"] == pytest.approx(1.00041, abs=1e-5)


def test_delay_margins_bracket_a_stability_change(paper):
    h = 0.02
    law = scenario_law(paper, "U2", h)
    A, B = paper.plant.A, paper.plant.B
    lo, hi = frozen.delay_margins(law, A, B, 1, "published", cap=0.2, tol=1e-3)
    assert 0 < hi < 20
    # just inside the margin rho < 1, one step outside rho >= 1 (published: whole steps)
    for ratio, stable in ((1 + hi / 100, True), (1 + hi / 100 + h, False)):
        n_true = round(ratio / h)
        plant = _plant(paper, h, n_true * h)
        lw = frozen._published(law, n_true)
        rho, _ = frozen.spectral_radius(frozen.frozen_matrix(lw, plant, 1), h)
        assert (rho < 1) == stable


def test_unstable_frozen_mode_has_no_margin(paper):
    law = scenario_law(paper, "U1", 0.02)
    assert frozen.delay_margins(law, paper.plant.A, paper.plant.B, 0, "own") == (None, None)
