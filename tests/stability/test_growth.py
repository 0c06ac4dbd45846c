"""Oracle: the spectral rate equals the growth of |z| in a long FMU co-simulation (~1 %)."""

import numpy as np
import pytest

from orchestrator.signals import SwitchingSignal
from orchestrator.stability import frozen
from orchestrator.stability.build import scenario_law
from orchestrator.stability.lifted import LiftedPlant

# the paper's signal is snapped to the coarse test grid whenever the scenario is re-validated
pytestmark = pytest.mark.filterwarnings("ignore:snapped:UserWarning")



def lifted_norm(x, u, L):
    """|z_k| with z_k = (x_k, u_{k-1}, .., u_{k-L}) from a recording (k >= L)."""
    # a direct window sum: a running sum would cancel once |z| has decayed by 1e-16
    u2 = np.sum(u ** 2, axis=1)
    win = np.lib.stride_tricks.sliding_window_view(u2, L).sum(axis=1)   # u_j .. u_{j+L-1}
    k = np.arange(L, len(x))
    return np.sqrt(np.sum(x[k] ** 2, axis=1) + win[k - L]), k


@pytest.mark.slow
@pytest.mark.parametrize("kind, mode", [("U1", 1), ("U2", 1), ("U2", 2), ("exact", 1)])
def test_spectral_rate_equals_simulated_growth(paper, cosim_for, kind, mode):
    h = paper.simulation.h
    law = scenario_law(paper, kind, h)
    fm = frozen.frozen_mode(law, LiftedPlant.from_modes(paper.plant.A, paper.plant.B, 1.0, h),
                            mode - 1)
    sig = SwitchingSignal([0.0], [mode])
    T = 120.0 if kind != "exact" else 30.0
    sim, start = cosim_for(1.0)
    with sim:
        res = sim.run(paper.controller(kind, signal=sig), sig, h=h, T=T, start_values=start)
    assert res.status == "ok"
    x = res.df[["x[1]", "x[2]"]].to_numpy()
    u = res.df[["u[1]"]].to_numpy()
    z, k = lifted_norm(x, u, law.N)
    t = k * h
    # maxima over 2 s windows (longer than the oscillation) in the first and last quarter
    # of the second half: the ratio of maxima grows like rho^k once one mode dominates
    w = int(round(2.0 / h))
    a = np.searchsorted(t, T / 2)
    b = len(t) - w
    rate = (np.log(z[b:].max()) - np.log(z[a:a + w].max())) / (t[b] - t[a])
    assert rate == pytest.approx(fm.rate, rel=0.01)
