"""Oracle: one step of the lifted map equals one step of the FMU co-simulation loop.

The loop is the real one (:class:`orchestrator.cosim.CoSimulation` stepping the plant FMU
through fmpy). For the first steps a wrapper feeds the controller random states instead of
the measured ones, so the controller's stored inputs and the FMU's delay line hold a random
input history; from then on the loop is closed and every recorded step k must satisfy
z_{k+1} = T_k z_k with z_k = (x_k, u_{k-1}, ..., u_{k-L}) read from the recording.
"""

import numpy as np
import pytest

from orchestrator.signals import SwitchingSignal
from orchestrator.stability.laws import law_of
from orchestrator.stability.lifted import LiftedLoop, LiftedPlant

# the paper's signal is snapped to the coarse test grid whenever the scenario is re-validated
pytestmark = pytest.mark.filterwarnings("ignore:snapped:UserWarning")



class Scrambled:
    """Pass a random state to the controller for the first ``warm`` calls."""

    def __init__(self, inner, warm, rng):
        self.inner, self.warm, self.rng, self.k = inner, warm, rng, 0
        for name in ("n_states", "n_inputs", "n_modes", "h"):
            setattr(self, name, getattr(inner, name))

    @property
    def tau(self):
        return self.inner.tau

    @property
    def prediction(self):
        return self.inner.prediction

    def reset(self, t0=0.0, x0=None, u_history=None):
        self.k = 0
        self.inner.reset(t0, x0=x0, u_history=u_history)

    def __call__(self, t, x, sigma):
        if self.k < self.warm:
            x = self.rng.normal(size=x.shape)
        self.k += 1
        return self.inner(t, x, sigma)


CASES = [  # controller, history, plant delay D (controller D_c = 1)
    ("U1", "own", 1.0),
    ("U2", "own", 1.0),
    ("exact", "own", 1.0),
    ("U1", "published", 1.1),
    ("U2", "published", 0.92),
    ("exact", "published", 1.06),
    ("U1", "own", 0.9734),       # a plant delay that is no multiple of h
    ("exact", "own", 1.0371),
]


@pytest.mark.parametrize("kind, history, D", CASES)
def test_one_step_map_equals_fmu_loop(paper, cosim_for, kind, history, D):
    h = paper.simulation.h
    rng = np.random.default_rng(16)
    sig = SwitchingSignal.random(3, 0.4, 1.6, 12.0, rng, grid=h)   # switches inside windows
    sc = paper.with_overrides({"controller.history": history, "plant.D": D,
                              "controller.delay": 1.0})
    ctrl = sc.controller(kind, signal=sig)
    law = law_of(ctrl)
    plant = LiftedPlant.from_modes(sc.plant.A, sc.plant.B, D, h)
    loop = LiftedLoop(plant, law.lags)
    warm = loop.L + 5
    T = 8.0
    sim, start = cosim_for(D)
    with sim:
        res = sim.run(Scrambled(ctrl, warm, rng), sig, h=h, T=T, start_values=start)
    assert res.status == "ok"
    x = res.df[["x[1]", "x[2]"]].to_numpy()
    u = res.df[["u[1]"]].to_numpy()
    modes = res.df["sigma"].to_numpy().astype(int) - 1
    n_steps = len(x) - 1
    modes_ahead = sig.modes_on_grid(h, n_steps + law.N + 2).astype(int) - 1
    worst, switches = 0.0, 0
    for k in range(warm, n_steps - 1):
        z = loop.state(x[k], u[k - 1::-1])
        z_next = loop.state(x[k + 1], u[k::-1])
        step = law.step_at(modes_ahead, k)
        switches += modes[k] != modes[k - 1]
        err = np.max(np.abs(loop.matrix(step, modes[k]) @ z - z_next))
        worst = max(worst, err / max(1.0, np.max(np.abs(z))))
    assert switches >= 3                 # the window covers dwell-window transients
    assert worst < 1e-12, worst
