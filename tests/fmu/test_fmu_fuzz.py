"""Random FMI call sequences (Hypothesis): never a crash, a hang or a status other than
OK/Error; an illegal call leaves the instance unchanged; Reset always recovers."""

from __future__ import annotations

import ctypes

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plant_helpers import ERROR, OK, Plant

pytestmark = pytest.mark.timeout(300, method="thread")

D_ = (ctypes.c_double * 1)
U_ = (ctypes.c_uint * 1)
I_ = (ctypes.c_int * 1)
NAN, INF = float("nan"), float("inf")


def catalogue(vr):
    u, D = vr["u[1]"], vr["D"]
    return [
        ("fmi2SetupExperiment", lambda: (0, 0.0, 0.0, 0, 0.0)),
        ("fmi2EnterInitializationMode", lambda: ()),
        ("fmi2ExitInitializationMode", lambda: ()),
        ("fmi2DoStep", lambda: (0.0, 0.1, 1)),
        ("fmi2DoStep", lambda: (0.1, 0.1, 1)),
        ("fmi2DoStep", lambda: (0.0, NAN, 1)),
        ("fmi2Terminate", lambda: ()),
        ("fmi2Reset", lambda: ()),
        ("fmi2SetReal", lambda: (U_(u), 1, D_(1.0))),
        ("fmi2SetReal", lambda: (U_(u), 1, D_(NAN))),
        ("fmi2SetReal", lambda: (U_(D), 1, D_(-1.0))),
        ("fmi2SetReal", lambda: (U_(D), 1, D_(0.25))),
        ("fmi2SetInteger", lambda: (U_(0), 1, I_(2))),
        ("fmi2SetInteger", lambda: (U_(0), 1, I_(99))),
        ("fmi2GetReal", lambda: (U_(0), 1, D_(0.0))),
        ("fmi2CancelStep", lambda: ()),
        ("fmi2SetDebugLogging", lambda: (1, 0, None)),
    ]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(st.lists(st.integers(0, 16), min_size=1, max_size=25))
def test_random_call_sequences(fmu213, calls):
    plant = Plant(fmu213)
    try:
        funcs = catalogue(plant.vr)
        for index in calls:
            name, args = funcs[index]
            before = plant.serialize()
            n_logs = len(plant.logs)
            status = plant.call(name, *args())
            assert status in (OK, ERROR), (name, status)
            new = [m for s, _, m in plant.logs[n_logs:] if s == ERROR]
            if status == ERROR:
                assert new, f"{name} returned Error without a message"
                if any("Illegal call sequence" in m for m in new):
                    assert plant.serialize() == before, name
        assert plant.call("fmi2Reset") == OK
        plant.initialize(0.0, D=0.3)
        plant.step(0.0, 0.1, u=1.0)
    finally:
        plant.free()
