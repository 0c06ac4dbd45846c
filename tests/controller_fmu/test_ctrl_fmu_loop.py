"""The controller FMU inside the fmpy loop equals the Python controller.

Plant FMU + controller FMU (through :class:`orchestrator.fmu_controller.FMUController`)
against plant FMU + the Python controller whose ``describe()`` built the FMU: x, u, the
prediction P and J agree to 1e-12 over-the-run relative (as tests/controller_core), tau
exactly; U1, U2 with and without dwell knowledge and the exact predictor, both
discretisations, the paper example and a random n = 3, m = 2, p = 4 system with a nonzero
input history.
"""

from __future__ import annotations

import pytest
from support.systems import SYSTEMS, TOL, columns, normwise, use_plant_expm

from fmus import plant_fmu
from fmus.controller.fmu import controller_fmu
from orchestrator import CoSimulation
from orchestrator.fmu_controller import FMUController

LAWS = [("U1", True), ("U1", False), ("U2", True), ("U2", False), ("exact", True)]


@pytest.fixture(scope="module")
def sims():
    opened = {}
    yield opened
    for sim in opened.values():
        sim.close()


def _pair(sims, system, py):
    if system.name not in sims:
        sims[system.name] = CoSimulation(plant_fmu(system.plant_spec()))
    sim = sims[system.name]
    start = system.plant_spec().start_values()
    ctrl = FMUController(controller_fmu(py.describe(), system.u_history))
    a = sim.run(py, system.signal, h=system.h, T=system.T, start_values=start)
    b = sim.run(ctrl, system.signal, h=system.h, T=system.T, start_values=start)
    ctrl.close()
    assert a.status == b.status == "ok", (a.message, b.message)
    assert b.attrs["controller"]["engine"] == "fmu"
    return a, b


def _errors(a, b):
    return {"x": normwise(columns(b, "x"), columns(a, "x")),
            "u": normwise(columns(b, "u"), columns(a, "u")),
            "P": normwise(columns(b, "P"), columns(a, "P")),
            "J": abs(b.cost() - a.cost()) / a.cost()}


@pytest.mark.slow
@pytest.mark.parametrize("system_name", sorted(SYSTEMS))
@pytest.mark.parametrize("discretization", ["exact", "compat"])
@pytest.mark.parametrize("kind,dwell", LAWS)
def test_fmu_loop_equals_python(sims, system_name, kind, dwell, discretization, monkeypatch):
    use_plant_expm(monkeypatch)
    system = SYSTEMS[system_name]()
    py = system.python(kind, use_dwell_time=dwell, discretization=discretization)
    a, b = _pair(sims, system, py)
    errors = _errors(a, b)
    assert (b.df["tau"] == a.df["tau"]).all()
    assert max(errors.values()) < TOL, errors


def test_paper_u1_fmu_loop(sims, monkeypatch):
    """A quick (not slow) instance: the paper's U1 loop with the controller FMU."""
    use_plant_expm(monkeypatch)
    system = SYSTEMS["paper"]()
    a, b = _pair(sims, system, system.python("U1"))
    errors = _errors(a, b)
    assert max(errors.values()) < TOL, errors
    assert b.df["tau"].max() > 0          # the dwell-time logic ran inside the FMU
