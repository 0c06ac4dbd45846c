"""Periodic switching: monodromy by two independent routes, and verdicts in co-simulation."""

import numpy as np
import pytest

from orchestrator.results import is_stable
from orchestrator.signals import SwitchingSignal
from orchestrator.stability.build import scenario_law, scenario_matrices
from orchestrator.stability.lifted import LiftedLoop, LiftedPlant
from orchestrator.stability.periodic import (
    IntervalTransfers,
    cyclic_words,
    exact_interval,
    monodromy_rate,
)

# the paper's signal is snapped to the coarse test grid whenever the scenario is re-validated
pytestmark = pytest.mark.filterwarnings("ignore:snapped:UserWarning")



def step_by_step_monodromy(law, plant, modes, dwells):
    """The product of every lifted step over one period (no interval decomposition)."""
    h = plant.h
    seq = np.concatenate([np.full(int(round(d / h)), m) for m, d in zip(modes, dwells)])
    ahead = np.tile(seq, 2 + law.N // len(seq))
    loop = LiftedLoop(plant, law.lags)
    M = np.eye(loop.dim)
    for k in range(len(seq)):
        M = loop.matrix(law.step_at(ahead, k), int(seq[k])) @ M
    return M


def test_cyclic_words_of_three_modes():
    words = cyclic_words(3)
    assert len([w for w in words if len(w) == 2]) == 3
    assert len([w for w in words if len(w) == 3]) == 2
    # proper 3-colourings of a 4-cycle (18) up to rotation: 1212-type (3) + 3 orbits of 4
    assert len([w for w in words if len(w) == 4]) == 6
    assert all(w[i] != w[(i + 1) % len(w)] for w in words for i in range(len(w)))


@pytest.mark.parametrize("kind, modes, dwells, tau_d", [
    ("U1", (0, 2), (0.9, 1.5), 0.9),
    ("U2", (0, 1, 2), (0.6, 1.2, 0.6), 0.6),
    ("U1", (1, 0, 2, 0), (0.3, 0.9, 0.6, 0.3), 0.3),
])
def test_interval_transfers_equal_the_step_by_step_product(paper, kind, modes, dwells, tau_d):
    h = 0.05
    plant = LiftedPlant.from_modes(paper.plant.A, paper.plant.B, 1.0, h)
    base = scenario_law(paper, kind, h, tau_d=2.0)
    grid = sorted({int(round(d / h)) for d in dwells} | {int(round(tau_d / h))})
    tr = IntervalTransfers(base, plant, grid)
    n_d = int(round(tau_d / h))
    blocks = [tr.transfer(s, int(round(d / h)), n_d) for s, d in zip(modes, dwells)]
    M_blocks = blocks[0]
    for b in blocks[1:]:
        M_blocks = b @ M_blocks
    M_steps = step_by_step_monodromy(base.with_dwell(n_d), plant, modes, dwells)
    assert np.max(np.abs(M_blocks - M_steps)) <= 1e-9 * np.max(np.abs(M_steps))


@pytest.mark.parametrize("modes, dwells", [((0, 1), (0.3, 0.4)),
                                           ((2, 0, 1, 0), (0.5, 0.3, 1.0, 0.35))])
def test_exact_predictor_monodromy_reduces_to_the_closed_loop_product(paper, modes, dwells):
    h = 0.05
    plant = LiftedPlant.from_modes(paper.plant.A, paper.plant.B, 1.0, h)
    law = scenario_law(paper, "exact", h)
    rho_lifted = np.max(np.abs(np.linalg.eigvals(
        step_by_step_monodromy(law, plant, modes, dwells))))
    K = scenario_matrices(paper)["K"]
    blocks = [exact_interval(plant, K, s, int(round(d / h))) for s, d in zip(modes, dwells)]
    rho_reduced, _ = monodromy_rate(blocks, sum(dwells))
    assert rho_lifted == pytest.approx(rho_reduced, rel=1e-8)


def periodic_signal(modes, dwells, T):
    period = sum(dwells)
    reps = int(np.ceil(T / period)) + 1
    starts = np.concatenate([[0.0], np.cumsum(np.tile(dwells, reps))[:-1]])
    return SwitchingSignal(np.round(starts, 9), np.tile(np.array(modes) + 1, reps))


@pytest.mark.slow
@pytest.mark.parametrize("modes, dwells, expect_stable", [
    ((0, 2), (12.0, 12.0), False),      # long stays in the frozen-unstable modes 1 and 3
    ((1, 2), (0.9, 3.0), True),
])
def test_periodic_verdict_agrees_with_cosimulation(paper, cosim_for, modes, dwells,
                                                   expect_stable):
    h = paper.simulation.h               # U1 with the scenario's tau_d = 0.9
    plant = LiftedPlant.from_modes(paper.plant.A, paper.plant.B, 1.0, h)
    base = scenario_law(paper, "U1", h, tau_d=2.0)
    n_d = int(round(0.9 / h))
    tr = IntervalTransfers(base, plant, sorted({int(round(d / h)) for d in dwells} | {n_d}))
    rho, rate = monodromy_rate([tr.transfer(s, int(round(d / h)), n_d)
                                for s, d in zip(modes, dwells)], sum(dwells))
    assert (rho < 1) == expect_stable and abs(rate) > 0.02      # a clear-cut case
    T = 8 * sum(dwells)
    sig = periodic_signal(modes, dwells, T)
    sim, start = cosim_for(1.0)
    with sim:
        res = sim.run(paper.controller("U1", signal=sig), sig, h=h, T=T, start_values=start)
    assert res.status == "ok"
    x = res.df[["x[1]", "x[2]"]].to_numpy()
    assert is_stable(res.df["time"].to_numpy(), x, T) == expect_stable
