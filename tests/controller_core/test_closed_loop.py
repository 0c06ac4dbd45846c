"""The closed loop through CoSimulation with the plant FMU: C core == Python controller.

The same plant FMU, signal and start values; one run with the Python controller, one
with its compiled twin. x, u, the prediction P and J agree to 1e-12 norm-wise relative
when both controllers use the plant's expm (fixture ``plant_expm``), and to 5e-12 against
the unmodified Python controller (scipy's expm; see test_agreement.py). U1, U2 with and
without dwell knowledge and the exact predictor, both discretisations, the paper example
and the random n = 3, m = 2, p = 4 system with a nonzero input history.
"""

from __future__ import annotations

import pytest
from core_support import twin
from support.systems import TOL, normwise

import controllers.exact
from controllers import predictors
from fmus import plant_fmu
from fmus.controller import zoh
from orchestrator import CoSimulation

LAWS = [("U1", True), ("U1", False), ("U2", True), ("U2", False), ("exact", True)]


@pytest.fixture(scope="module")
def sims(request):
    opened = {}
    yield opened
    for sim in opened.values():
        sim.close()


def _sim(sims, system):
    if system.name not in sims:
        sims[system.name] = CoSimulation(plant_fmu(system.plant_spec()))
    return sims[system.name]


def _columns(result, base):
    return result.df[[c for c in result.df.columns if c.startswith(base + "[")]].to_numpy()


def _pair(sims, system, py):
    sim = _sim(sims, system)
    start = system.plant_spec().start_values()
    a = sim.run(py, system.signal, h=system.h, T=system.T, start_values=start)
    b = sim.run(twin(py), system.signal, h=system.h, T=system.T, start_values=start)
    assert a.status == b.status == "ok"
    assert b.attrs["controller"]["engine"] == "c"
    return a, b


def _errors(a, b):
    return {"x": normwise(_columns(b, "x"), _columns(a, "x")),
            "u": normwise(_columns(b, "u"), _columns(a, "u")),
            "P": normwise(_columns(b, "P"), _columns(a, "P")),
            "J": abs(b.cost() - a.cost()) / a.cost(),
            "tau": normwise(b.df["tau"], a.df["tau"]) if a.df["tau"].any() else 0.0}


@pytest.mark.slow
@pytest.mark.parametrize("discretization", ["exact", "compat"])
@pytest.mark.parametrize("kind,dwell", LAWS)
def test_closed_loop_equals_python(sims, system, kind, dwell, discretization, monkeypatch):
    monkeypatch.setattr(predictors, "zoh", zoh)
    monkeypatch.setattr(controllers.exact, "zoh", zoh)
    py = system.python(kind, use_dwell_time=dwell, discretization=discretization)
    a, b = _pair(sims, system, py)
    errors = _errors(a, b)
    assert errors["tau"] == 0.0
    assert max(errors.values()) < TOL, errors


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["U1", "U2", "exact"])
def test_closed_loop_published_history_with_delay_mismatch(sims, system, kind, monkeypatch):
    """D_c = 0.95 D with the published scripts' history alignment (needs the true D)."""
    monkeypatch.setattr(predictors, "zoh", zoh)
    monkeypatch.setattr(controllers.exact, "zoh", zoh)
    delay = round(0.95 * system.D / system.h) * system.h
    py = system.python(kind, history="published", delay=delay)
    a, b = _pair(sims, system, py)
    errors = _errors(a, b)
    assert max(errors.values()) < TOL, errors


@pytest.mark.slow
@pytest.mark.parametrize("kind,dwell", LAWS)
def test_closed_loop_against_scipy_expm_oracle(sims, system, kind, dwell):
    py = system.python(kind, use_dwell_time=dwell)
    a, b = _pair(sims, system, py)
    errors = _errors(a, b)
    assert max(errors.values()) < 5e-12, errors


def test_paper_u1_closed_loop_is_stable_and_equal(sims, plant_expm):
    """A quick (not slow) instance: the paper's U1 loop, J equal and the state decaying."""
    from support.systems import paper_system

    from orchestrator.results import is_stable

    system = paper_system()
    a, b = _pair(sims, system, system.python("U1"))
    assert abs(b.cost() - a.cost()) < TOL * a.cost()
    x = _columns(b, "x")
    assert is_stable(b.df["time"].to_numpy(), x, system.T)
