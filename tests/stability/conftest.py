"""Shared fixtures: the paper scenario at a coarse step, its FMU, a co-simulation."""

import warnings

import pytest

from orchestrator.cosim import CoSimulation
from orchestrator.scenario import Scenario
from orchestrator.signals import SwitchingSignal

#: Coarse step of the loop tests: N = D / h = 50 lifted inputs, a fast co-simulation.
H = 0.02


@pytest.fixture(scope="session")
def paper():
    with warnings.catch_warnings():      # the paper's signal is snapped to the coarse grid
        warnings.simplefilter("ignore", UserWarning)
        return Scenario.load("paper", {"simulation.h": H, "signal.snap": True})


@pytest.fixture(scope="session")
def one_mode():
    return SwitchingSignal([0.0], [1])


def plant_fmu_for(paper, D):
    """The cached plant FMU and its start values for the paper's modes with delay D."""
    fmus = pytest.importorskip("fmus")
    from fmus.spec import PlantSpec

    spec = PlantSpec(paper.plant.A, paper.plant.B, D, x0=[1.0, -1.0], u_history=[0.0],
                     integrator="exact", max_state_norm=1e300)
    return fmus.plant_fmu(spec), spec.start_values()


@pytest.fixture(scope="session")
def cosim_for(paper):
    """A factory: a CoSimulation context for the paper's plant with delay D."""
    def make(D):
        path, start = plant_fmu_for(paper, D)
        return CoSimulation(path), start
    return make
