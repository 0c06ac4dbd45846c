"""Shared fixtures: the paper scenario, its plant FMU (cached build) and a co-simulation."""

import numpy as np
import pytest

from orchestrator.cosim import CoSimulation
from orchestrator.scenario import Scenario


@pytest.fixture(scope="session")
def paper():
    return Scenario.load("paper")


@pytest.fixture(scope="session")
def paper_fmu(paper):
    fmus = pytest.importorskip("fmus")
    return fmus.plant_fmu(paper.plant_spec())


@pytest.fixture(scope="module")
def paper_sim(paper_fmu):
    with CoSimulation(paper_fmu) as sim:
        yield sim


class Scripted:
    """A duck-typed controller returning prescribed controls (no feedback)."""

    def __init__(self, controls, n_states=2, n_modes=3, h=1e-3):
        self.controls = np.asarray(controls, dtype=float)
        self.n_states, self.n_inputs = n_states, self.controls.shape[1]
        self.n_modes, self.h, self.tau = n_modes, h, 0.0
        self.prediction = np.zeros(n_states)
        self.k = 0

    def reset(self, t0=0.0, x0=None, u_history=None):
        self.k = 0

    def __call__(self, t, x, sigma):
        u = self.controls[min(self.k, len(self.controls) - 1)]
        self.k += 1
        return u


@pytest.fixture
def scripted():
    return Scripted
