"""FMU states of the controller FMU: get/set and serialize/deserialize, input history
included, and the undo of a tentative sample when an input changes at the same point."""

from __future__ import annotations

import numpy as np
import pytest
from support.systems import random_system

from fmus.controller.fmu import controller_fmu
from orchestrator.fmu_controller import FMUController

STEPS, SPLIT = 120, 60      # D = 30 h: the restored history is the whole delay window


@pytest.fixture(scope="module", params=["U2", "exact", "U1"])
def path(request):
    system = random_system()
    return controller_fmu(system.python(request.param).describe(), system.u_history)


def _inputs(seed=3):
    """Random states and the system's own modes (the exact predictor checks them)."""
    rng = np.random.default_rng(seed)
    sig = random_system().signal
    t = np.arange(STEPS) * random_system().h
    at = np.searchsorted(sig.instants, t + 1e-9, side="right") - 1
    return rng.normal(size=(STEPS, 3)), np.asarray(sig.modes)[at]


def _run(ctrl, xs, sigmas, k0, k1):
    return np.array([ctrl(k * ctrl.h, xs[k], int(sigmas[k])) for k in range(k0, k1)])


def test_set_state_replays_the_same_controls(path):
    xs, sigmas = _inputs()
    ctrl = FMUController(path)
    ctrl.reset(0.0)
    first = _run(ctrl, xs, sigmas, 0, SPLIT)
    state = ctrl._fmu.getFMUstate()
    tail = _run(ctrl, xs, sigmas, SPLIT, STEPS)
    ctrl._fmu.setFMUstate(state)
    again = _run(ctrl, xs, sigmas, SPLIT, STEPS)
    np.testing.assert_array_equal(again, tail)
    assert np.abs(first).max() > 0 and np.abs(tail).max() > 0
    ctrl._fmu.freeFMUstate(state)
    ctrl.close()


def test_serialized_state_restores_into_a_new_instance(path):
    xs, sigmas = _inputs(5)
    a = FMUController(path)
    a.reset(0.0, u_history=[0.2, -0.1])
    _run(a, xs, sigmas, 0, SPLIT)
    state = a._fmu.getFMUstate()
    blob = a._fmu.serializeFMUstate(state)
    a._fmu.freeFMUstate(state)
    tail = _run(a, xs, sigmas, SPLIT, STEPS)
    b = FMUController(path)
    b.reset(0.0)                        # other u_history: the blob brings its own
    restored = b._fmu.deSerializeFMUstate(blob)
    b._fmu.setFMUstate(restored)
    b._fmu.freeFMUstate(restored)
    np.testing.assert_array_equal(_run(b, xs, sigmas, SPLIT, STEPS), tail)
    a.close()
    b.close()


def test_damaged_blob_is_refused(path):
    from fmpy.fmi1 import FMICallException

    xs, sigmas = _inputs()
    ctrl = FMUController(path)
    ctrl.reset(0.0)
    _run(ctrl, xs, sigmas, 0, 10)
    state = ctrl._fmu.getFMUstate()
    blob = bytearray(ctrl._fmu.serializeFMUstate(state))
    blob[len(blob) // 2] ^= 0x40
    with pytest.raises(FMICallException):
        ctrl._fmu.deSerializeFMUstate(bytes(blob))
    assert any("[Error]" in line for line in ctrl.log_tail)
    ctrl.close()


def test_changing_an_input_after_reading_u_undoes_the_sample(path):
    """Set x = a, read u, set x = b, read u: the second u is the sample with b only."""
    xs, sigmas = _inputs(7)
    ref = FMUController(path)
    ref.reset(0.0)
    want = _run(ref, xs, sigmas, 0, 20)
    ctrl = FMUController(path)
    ctrl.reset(0.0)
    fmu, vr = ctrl._fmu, ctrl.variables
    x_vr = [vr[f"x[{i}]"].valueReference for i in (1, 2, 3)]
    u_vr = [vr[f"u[{j}]"].valueReference for j in (1, 2)]
    for k in range(20):
        fmu.setReal(x_vr, list(xs[k] + 1.0))             # a wrong value first
        fmu.setInteger([vr["sigma"].valueReference], [int(sigmas[k])])
        fmu.getReal(u_vr)
        fmu.setReal(x_vr, list(xs[k]))                   # the right one
        got = fmu.getReal(u_vr)
        assert fmu.getReal(u_vr) == got                 # read twice: computed once
        np.testing.assert_array_equal(got, want[k])
        fmu.doStep(k * ctrl.h, ctrl.h)
        # before an input is set at t_{k+1}, u shows u_k (the Jacobi view)
        np.testing.assert_array_equal(fmu.getReal(u_vr), want[k])
    ref.close()
    ctrl.close()
