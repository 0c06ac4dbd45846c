"""Checklist B (and the state machine of checklist A): every bad call returns fmi2Error
with a log message, never a crash or a hang, and leaves the instance as documented."""

from __future__ import annotations

import ctypes
import math
import struct

import numpy as np
import pytest
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CoSimulation, fmi2ModelExchange
from plant_helpers import ERROR, OK, matrices

from fmus.variables import fmi2_value_references

pytestmark = pytest.mark.timeout(60, method="thread")

HEADER_SIZE = 72  # magic 8 + version 4 + byte order 4 + GUID 48 + size 8 (fmu_state.c)
SIGMA = fmi2_value_references(2, 1, 3)["sigma"]
NAN, INF = float("nan"), float("inf")


def reals(*values):
    return (ctypes.c_double * len(values))(*values)


def vrs(*refs):
    return (ctypes.c_uint * len(refs))(*refs)


def ints(*values):
    return (ctypes.c_int * len(values))(*values)


def set_real(plant, name, value) -> int:
    return plant.call("fmi2SetReal", vrs(plant.vr[name]), 1, reals(value))


def state_body(plant) -> bytes:
    """Serialized state without the phase field and the checksum."""
    blob = plant.serialize()
    return blob[:HEADER_SIZE] + blob[HEADER_SIZE + 4:-8]


def running(plant, D=0.3, steps=5, h=0.1):
    plant.initialize(0.0, D=D)
    for k in range(steps):
        plant.step(k * h, h, u=float(k))
    return steps * h


# ------------------------------------------------------------------ B1 non-finite inputs
@pytest.mark.parametrize("value", [NAN, INF, -INF])
@pytest.mark.parametrize("when", ["init", "mid-run", "switch"])
def test_non_finite_input_rejected_buffer_unchanged(plant, value, when):
    if when == "init":
        plant.fmu.setupExperiment(startTime=0.0)
        plant.fmu.enterInitializationMode()
    else:
        running(plant)
        if when == "switch":
            plant.set_values({"sigma": 2})
    before = state_body(plant)
    plant.expect_error("fmi2SetReal", vrs(plant.vr["u[1]"]), 1, reals(value),
                       match="inputs must be finite")
    assert state_body(plant) == before
    assert plant.call("fmi2Reset") == OK
    running(plant)


def test_set_is_all_or_nothing(plant):
    t = running(plant)
    u_before = plant.get("u[1]")
    status = plant.call("fmi2SetReal", vrs(plant.vr["u[1]"], plant.vr["D"]), 2, reals(9.0, 1.0))
    assert status == ERROR
    assert any("fixed parameter" in m for m in plant.messages())
    np.testing.assert_array_equal(plant.get("u[1]"), u_before)
    assert t > 0


# ------------------------------------------------------------------ B2, B5 parameters
@pytest.mark.parametrize(("name", "value", "match"), [
    ("D", NAN, "D = nan must be a finite number > 0"),
    ("D", INF, "D = inf must be a finite number > 0"),
    ("D", 0.0, "D = 0 must be a finite number > 0"),
    ("D", -0.0, "D = -0 must be a finite number > 0"),
    ("D", -1.0, "D = -1 must be a finite number > 0"),
    ("max_state_norm", 0.0, "max_state_norm = 0 must be"),
    ("max_state_norm", NAN, "max_state_norm = nan must be"),
    ("A[2,1,2]", NAN, "A[2,1,2] = nan must be a finite number"),
    ("B[3,2,1]", -INF, "B[3,2,1] = -inf must be a finite number"),
    ("x0[2]", INF, "x0[2] = inf must be a finite number"),
    ("u_history[1]", NAN, "u_history[1] = nan must be a finite number"),
    ("x0[1]", 1e11, "|x0| = 1e+11 exceeds max_state_norm"),
    ("integrator", 3, "integrator = 3 must be 1 (exact) or 2 (explicit Euler)"),
    ("integrator", 0, "integrator = 0 must be 1"),
    ("max_buffer_samples", 1, "max_buffer_samples = 1 must be in [2, 100000000]"),
    ("max_buffer_samples", 2**31 - 1, "max_buffer_samples = 2147483647 must be in"),
])
def test_bad_parameter_rejected_at_exit_initialization(plant, name, value, match):
    plant.fmu.setupExperiment(startTime=0.0)
    plant.fmu.enterInitializationMode()
    plant.set_values({name: value})
    plant.expect_error("fmi2ExitInitializationMode", match=match)
    plant.expect_error("fmi2DoStep", 0.0, 0.1, 1, match="Illegal call sequence")
    assert plant.call("fmi2Reset") == OK
    running(plant)


def test_all_parameter_problems_reported_at_once(plant):
    plant.fmu.setupExperiment(startTime=0.0)
    plant.fmu.enterInitializationMode()
    plant.set_values({"D": -1.0, "A[1,1,1]": NAN, "integrator": 5})
    assert plant.call("fmi2ExitInitializationMode") == ERROR
    text = "\n".join(plant.messages())
    for part in ("D = -1", "A[1,1,1] = nan", "integrator = 5"):
        assert part in text


@pytest.mark.parametrize("direction", [1, -1])
def test_delay_one_ulp_off_a_multiple_gives_the_same_index(fmu213, make_plant, direction):
    h, N = 0.1, 3
    exact, off = make_plant(fmu213), make_plant(fmu213)
    exact.initialize(0.0, D=N * h)
    off.initialize(0.0, D=math.nextafter(N * h, direction * INF))
    for k in range(12):
        exact.step(k * h, h, u=float(k))
        off.step(k * h, h, u=float(k))
        np.testing.assert_array_equal(exact.u_delayed(), off.u_delayed())


# ------------------------------------------------------------------ B3 step sizes
@pytest.mark.parametrize("h", [0.0, -0.0, -1e-12, NAN, INF, -INF])
def test_bad_step_size_rejected(plant, h):
    running(plant, steps=0)
    plant.expect_error("fmi2DoStep", 0.0, h, 1, match="must be a finite number > 0")
    plant.expect_error("fmi2DoStep", 0.0, 0.1, 1, match="Illegal call sequence")


def test_step_too_small_to_advance_time(plant):
    t = running(plant, steps=10)
    plant.expect_error("fmi2DoStep", t, 5e-324, 1, match="too small to advance")


def test_tiny_positive_step_at_zero_is_accepted(plant):
    running(plant, steps=0)
    plant.step(0.0, 5e-324, u=1.0)
    plant.step(5e-324, 0.1, u=1.0)


def test_huge_step_is_finite_work(plant):
    """h = 1e300: one exponential with many squarings; the guard ends it, no hang."""
    plant.initialize(0.0, D=0.5, **{"A[1,1,1]": 1.0})
    plant.expect_error("fmi2DoStep", 0.0, 1e300, 1, match="diverged")


def test_step_past_stop_time_rejected(plant):
    plant.initialize(0.0, stop=1.0, D=0.3)
    for k in range(9):
        plant.step(k * 0.1, 0.1)
    plant.expect_error("fmi2DoStep", 0.9, 0.2, 1, match="passes stopTime = 1")


def test_stop_time_undefined_value_ignored(plant):
    assert plant.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, NAN) == OK
    plant.fmu.enterInitializationMode()
    plant.fmu.exitInitializationMode()
    plant.step(0.0, 0.1)


# ------------------------------------------------------------------ B4 communication points
@pytest.mark.parametrize(("t", "expected"), [(0.7, "expected 0.5"), (0.4, "expected 0.5"),
                                             (NAN, "expected 0.5"), (0.5 + 1e-6, "expected 0.5")])
def test_wrong_communication_point_rejected(plant, t, expected):
    running(plant)
    plant.expect_error("fmi2DoStep", t, 0.1, 1, match=expected)


def test_first_step_must_start_at_start_time(plant):
    plant.initialize(1.0, D=0.3)
    plant.expect_error("fmi2DoStep", 0.0, 0.1, 1, match="currentCommunicationPoint = 0, "
                                                        "expected 1")


def test_one_ulp_jitter_accepted(plant):
    t = running(plant)
    plant.step(math.nextafter(t, INF), 0.1)
    plant.step(math.nextafter(t + 0.1, -INF), 0.1)


# ------------------------------------------------------------------ B6 long delays
def test_buffer_cap_enforced(plant):
    plant.initialize(0.0, D=100.0, max_buffer_samples=50)
    status, k = OK, 0
    while status == OK and k < 200:
        status = plant.call("fmi2DoStep", k * 1.0, 1.0, 1)
        k += 1
    assert status == ERROR and 45 <= k <= 52
    assert any("needs more than max_buffer_samples = 50" in m for m in plant.messages())


def test_long_delay_within_cap(plant):
    """D / h = 10^4 samples: the buffer grows as needed and the step arrives on time."""
    h, N = 1e-4, 10_000
    plant.initialize(0.0, D=N * h)
    fmu, vr_u = plant.fmu, plant.vr["u[1]"]
    for k in range(N + 1):
        fmu.setReal([vr_u], [1.0 if k == 0 else 0.0])
        fmu.doStep(k * h, h)
        if k == N - 2:
            assert plant.u_delayed()[0] == 0.0
    assert plant.u_delayed()[0] == 0.0  # u_0 acted on [D, D + h) only
    np.testing.assert_allclose(plant.x()[0], h, rtol=1e-9)


# ------------------------------------------------------------------ B7 value references
def test_unknown_value_references(plant):
    running(plant)
    bad = max(plant.vr.values()) + 1
    plant.expect_error("fmi2GetReal", vrs(bad), 1, reals(0.0), match=f"unknown value "
                                                                      f"reference {bad}")
    assert plant.call("fmi2Reset") == OK
    running(plant)
    plant.expect_error("fmi2SetInteger", vrs(0), 1, ints(1),         # 0 is x[1], a Real
                       match="unknown value reference 0")
    plant.call("fmi2Reset")
    running(plant)
    plant.expect_error("fmi2GetBoolean", vrs(0), 1, ints(0), match="no such variables")


def test_null_arrays(plant):
    running(plant)
    assert plant.call("fmi2GetReal", None, 0, None) == OK          # nvr == 0 is a no-op
    plant.expect_error("fmi2GetReal", None, 1, reals(0.0), match="vr or value is NULL")


def test_outputs_cannot_be_set(plant):
    running(plant)
    plant.expect_error("fmi2SetReal", vrs(plant.vr["x[2]"]), 1, reals(1.0),
                       match="is an output (x[2])")


# ------------------------------------------------------------------ B8 mode index
@pytest.mark.parametrize("sigma", [-1, 0, 4, 2**31 - 1, -2**31])
def test_sigma_out_of_range_rejected(plant, sigma):
    running(plant)
    plant.set_values({"sigma": 2})
    plant.expect_error("fmi2SetInteger", vrs(SIGMA), 1, ints(sigma),
                       match=f"sigma = {sigma} rejected: the mode must be in 1..3")
    assert plant.fmu.getInteger([SIGMA]) == [2]


def test_sigma_boundaries_accepted_and_chattering(plant):
    running(plant)
    for k in range(5, 25):
        plant.step(k * 0.1, 0.1, u=1.0, sigma=1 if k % 2 else 3)


# ------------------------------------------------------------------ B9 divergence
def test_unstable_mode_hits_divergence_guard(plant):
    plant.initialize(0.0, D=0.2, max_state_norm=1e6, **{"A[1,1,1]": 1.0, "A[1,2,2]": 1.0,
                                                        "x0[1]": 1.0})
    status, k = OK, 0
    while status == OK and k < 10_000:
        status = plant.call("fmi2DoStep", k * 0.1, 0.1, 1)
        k += 1
    assert status == ERROR
    msg = [m for m in plant.messages() if "diverged" in m][-1]
    assert "state diverged at t = " in msg and "exceeds max_state_norm = 1e+06" in msg
    assert 1e6 < plant.x()[0] < 1e7      # caught at the first step above the bound


def test_nonfinite_state_is_divergence(plant):
    plant.initialize(0.0, D=0.2, max_state_norm=1e300, **{"A[1,1,1]": 1e3, "x0[1]": 1.0})
    plant.expect_error("fmi2DoStep", 0.0, 10.0, 1, match="diverged")


# ------------------------------------------------------------------ B10 call sequences
def test_out_of_order_calls(plant):
    plant.expect_error("fmi2DoStep", 0.0, 0.1, 1, match="fmi2DoStep: Illegal call sequence")
    plant.expect_error("fmi2GetReal", vrs(0), 1, reals(0.0), match="Illegal call sequence")
    plant.expect_error("fmi2ExitInitializationMode", match="Illegal call sequence")
    plant.fmu.setupExperiment(startTime=0.0)
    plant.fmu.enterInitializationMode()
    plant.expect_error("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0, match="Illegal call")
    plant.expect_error("fmi2EnterInitializationMode", match="Illegal call sequence")
    plant.expect_error("fmi2DoStep", 0.0, 0.1, 1, match="Illegal call sequence")
    plant.expect_error("fmi2Terminate", match="Illegal call sequence")
    plant.fmu.exitInitializationMode()
    plant.step(0.0, 0.1, u=1.0)
    plant.get("x[1]")                                  # Get after Set without a step: allowed
    plant.fmu.terminate()
    plant.expect_error("fmi2Terminate", match="Illegal call sequence (the instance is in "
                                              "state Terminated)")
    plant.expect_error("fmi2DoStep", 0.1, 0.1, 1, match="Illegal call sequence")
    plant.expect_error("fmi2SetReal", vrs(plant.vr["u[1]"]), 1, reals(1.0),
                       match="Illegal call sequence")
    assert plant.call("fmi2Reset") == OK


def test_fixed_parameters_rejected_after_initialization(plant):
    running(plant)
    for name in ("D", "A[1,1,1]", "B[2,1,1]", "x0[1]", "u_history[1]", "max_state_norm"):
        before = plant.get(name)
        plant.expect_error("fmi2SetReal", vrs(plant.vr[name]), 1, reals(0.5),
                           match=f"{name} is a fixed parameter")
        np.testing.assert_array_equal(plant.get(name), before)
        plant.call("fmi2Reset")
        running(plant)
    plant.expect_error("fmi2SetInteger", vrs(plant.vr["integrator"]), 1, ints(2),
                       match="integrator is a fixed parameter")


PHASES = ("Instantiated", "InitializationMode", "StepComplete", "Terminated", "Error")


def goto(plant, phase):
    if phase == "Instantiated":
        return
    plant.fmu.setupExperiment(startTime=0.0)
    plant.fmu.enterInitializationMode()
    if phase == "InitializationMode":
        return
    plant.fmu.exitInitializationMode()
    if phase == "Terminated":
        plant.fmu.terminate()
    elif phase == "Error":
        plant.call("fmi2DoStep", 0.0, -1.0, 1)


CALLS = {  # function: (args, phases where it is allowed)
    "fmi2SetupExperiment": ((0, 0.0, 0.0, 0, 0.0), {"Instantiated"}),
    "fmi2EnterInitializationMode": ((), {"Instantiated"}),
    "fmi2ExitInitializationMode": ((), {"InitializationMode"}),
    "fmi2DoStep": ((0.0, 0.1, 1), {"StepComplete"}),
    "fmi2Terminate": ((), {"StepComplete"}),
    "fmi2GetReal": ((vrs(0), 1, reals(0.0)), {"InitializationMode", "StepComplete",
                                              "Terminated", "Error"}),
    "fmi2SetReal": ((vrs(3), 1, reals(1.0)), {"Instantiated", "InitializationMode",
                                              "StepComplete"}),
    "fmi2SetInteger": ((vrs(SIGMA), 1, ints(2)), {"Instantiated", "InitializationMode",
                                              "StepComplete"}),
    "fmi2GetRealStatus": ((2, reals(0.0)), {"StepComplete", "Terminated"}),
    "fmi2CancelStep": ((), set()),
    "fmi2Reset": ((), set(PHASES)),
}


@pytest.mark.parametrize("phase", PHASES)
@pytest.mark.parametrize("function", sorted(CALLS))
def test_state_machine_table(fmu213, make_plant, phase, function):
    plant = make_plant(fmu213)
    goto(plant, phase)
    args, allowed = CALLS[function]
    before = plant.serialize()
    if phase in allowed:
        assert plant.call(function, *args) == OK
    else:
        plant.expect_error(function, *args, match="Illegal call sequence")
        assert plant.serialize() == before       # an illegal call changes nothing


# ------------------------------------------------------------------ B11 instantiate abuse
def raw_instantiate(plant, name=b"x", kind=fmi2CoSimulation, guid=None, callbacks="own"):
    cb = ctypes.byref(plant.callbacks) if callbacks == "own" else callbacks
    guid = plant.built.md.guid.encode() if guid is None else guid
    return plant.fmu._functions["fmi2Instantiate"](name, kind, guid, b"file:///tmp", cb, 0, 0)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"name": None}, "missing instance name"),
    ({"name": b""}, "missing instance name"),
    ({"guid": b"{wrong}"}, "wrong GUID"),
    ({"guid": None}, None),
    ({"kind": fmi2ModelExchange}, "Co-Simulation only"),
])
def test_instantiate_rejects_bad_arguments(plant, kwargs, match):
    if "guid" in kwargs and kwargs["guid"] is None:
        result = plant.fmu._functions["fmi2Instantiate"](b"x", fmi2CoSimulation, None,
                                                          b"", ctypes.byref(plant.callbacks),
                                                          0, 0)
        match = "wrong GUID"
    else:
        result = raw_instantiate(plant, **kwargs)
    assert result is None
    assert any(match in m for m in plant.messages())


def test_instantiate_without_callbacks(plant):
    assert raw_instantiate(plant, callbacks=None) is None
    empty = fmi2CallbackFunctions()
    empty.logger = plant.callbacks.logger
    assert raw_instantiate(plant, callbacks=ctypes.byref(empty)) is None
    assert any("allocateMemory and freeMemory" in m for m in plant.messages())


def test_instance_name_and_callbacks_are_copied(plant):
    name = ctypes.create_string_buffer(b"original")
    cb = fmi2CallbackFunctions()
    cb.logger, cb.allocateMemory = plant.callbacks.logger, plant.callbacks.allocateMemory
    cb.freeMemory = plant.callbacks.freeMemory
    inst = plant.fmu._functions["fmi2Instantiate"](name, fmi2CoSimulation,
                                                    plant.built.md.guid.encode(), b"",
                                                    ctypes.byref(cb), 0, 0)
    assert inst is not None
    name.value = b"XXXXXXXX"
    cb.logger = type(cb.logger)()                      # caller's struct overwritten
    plant.fmu._functions["fmi2DoStep"](inst, 0.0, 0.1, 1)  # illegal: logs with the copies
    plant.fmu._functions["fmi2FreeInstance"](inst)
    assert plant.log_names[-1] == "original"


def test_many_instances_alive(plant):
    insts = [raw_instantiate(plant, name=f"i{k}".encode()) for k in range(2000)]
    assert all(i is not None for i in insts)
    for i in insts:
        plant.fmu._functions["fmi2FreeInstance"](i)
    plant.fmu._functions["fmi2FreeInstance"](None)    # NULL is a no-op


# ------------------------------------------------------------------ B12 logging
def test_unknown_log_category(plant):
    cats = (ctypes.c_char_p * 1)(b"bad%s%n#")
    plant.expect_error("fmi2SetDebugLogging", 1, 1, cats,
                       match="unknown log category 'bad%s%n##'")


def test_null_categories(plant):
    plant.expect_error("fmi2SetDebugLogging", 1, 2, None, match="categories is NULL")


def test_logging_categories_honoured(fmu213, make_plant):
    quiet = make_plant(fmu213, logging_on=False)
    running(quiet)
    assert quiet.logs == []
    loud = make_plant(fmu213, logging_on=True)
    running(loud)
    assert [c for s, c, m in loud.logs if "initialized" in m] == ["logEvents"]
    loud.fmu.reset()
    loud.fmu.setDebugLogging(False, [])
    n = len(loud.logs)
    running(loud)
    assert len(loud.logs) == n
    loud.fmu.reset()
    loud.fmu.setDebugLogging(False, [])
    loud.fmu.setDebugLogging(True, ["logEvents"])
    running(loud)
    assert any("initialized" in m for m in loud.messages()[n:])


def test_errors_logged_even_when_logging_is_off(plant):
    running(plant)
    plant.expect_error("fmi2DoStep", 9.0, 0.1, 1, match="expected 0.5")
    assert plant.logs[-1][1] == "logStatusError"


# ------------------------------------------------------------------ B13 state abuse, misc
def test_state_get_free_cycles(plant):
    running(plant)
    for _ in range(200):
        s = plant.fmu.getFMUstate()
        plant.fmu.freeFMUstate(s)


def test_serialize_with_wrong_size(plant):
    running(plant)
    s = plant.fmu.getFMUstate()
    size = ctypes.c_size_t()
    plant.fmu.fmi2SerializedFMUstateSize(plant.fmu.component, s, ctypes.byref(size))
    buf = ctypes.create_string_buffer(size.value)
    plant.expect_error("fmi2SerializeFMUstate", s, buf, size.value - 1,
                       match="but the state needs")


def test_state_taken_before_reset_restores_everything(plant):
    running(plant)
    s = plant.fmu.getFMUstate()
    x = plant.x()
    plant.fmu.reset()
    plant.fmu.setFMUstate(s)
    np.testing.assert_array_equal(plant.x(), x)
    plant.step(0.5, 0.1)


@pytest.mark.parametrize(("function", "args", "match"), [
    ("fmi2GetDirectionalDerivative", (None, 0, None, 0, None, None), "not supported"),
    ("fmi2SetRealInputDerivatives", (vrs(3), 1, ints(1), reals(0.0)), "canInterpolateInputs"),
    ("fmi2GetRealOutputDerivatives", (vrs(0), 1, ints(1), reals(0.0)), "maxOutputDerivative"),
    ("fmi2EnterEventMode", (), "Co-Simulation only"),
    ("fmi2GetDerivatives", (reals(0.0, 0.0), ctypes.c_size_t(2)), "Co-Simulation only"),
    ("fmi2SetTime", (ctypes.c_double(1.0),), "Co-Simulation only"),
    ("fmi2NewDiscreteStates", (None,), "Co-Simulation only"),
    ("fmi2GetStringStatus", (1, ctypes.byref(ctypes.c_char_p())), "not supported"),
    ("fmi2GetIntegerStatus", (0, ints(0)), "not supported"),
])
def test_unsupported_functions(plant, function, args, match):
    running(plant)
    plant.expect_error(function, *args, match=match)


def test_status_functions(plant):
    t = running(plant)
    value = ctypes.c_double()
    assert plant.call("fmi2GetRealStatus", 2, ctypes.byref(value)) == OK
    assert value.value == pytest.approx(t)
    flag = ctypes.c_int(7)
    assert plant.call("fmi2GetBooleanStatus", 3, ctypes.byref(flag)) == OK
    assert flag.value == 0


def test_interleaved_instances_equal_sequential(fmu213, make_plant):
    """No global mutable state: two instances with different parameters, interleaved."""
    def params(D):
        A = np.array([[[0.0, 1.0], [-2.0, -0.3]]] * 3)
        B = np.array([[[0.0], [1.0]]] * 3)
        return {"D": D, **matrices(A, B)}

    a, b = make_plant(fmu213), make_plant(fmu213)
    a.initialize(0.0, **params(0.3))
    b.initialize(0.0, **params(0.55))
    xa, xb = [], []
    for k in range(40):
        a.step(k * 0.1, 0.1, u=1.0)
        b.step(k * 0.1, 0.1, u=-1.0)
        xa.append(a.x())
        xb.append(b.x())
    for D, u, xs in ((0.3, 1.0, xa), (0.55, -1.0, xb)):
        c = make_plant(fmu213)
        c.initialize(0.0, **params(D))
        seq = []
        for k in range(40):
            c.step(k * 0.1, 0.1, u=u)
            seq.append(c.x())
        assert np.array(seq).tobytes() == np.array(xs).tobytes()


def test_instances_in_two_threads_equal_sequential(fmu213, make_plant):
    """One instance per thread (ctypes releases the GIL): same bits as sequential runs."""
    import threading

    def work(plant, D, out):
        plant.initialize(0.0, D=D, **{"A[1,1,2]": 1.0, "A[1,2,1]": -1.0})
        fmu, vr_u = plant.fmu, plant.vr["u[1]"]
        for k in range(3000):
            fmu.setReal([vr_u], [np.cos(0.01 * k)])
            fmu.doStep(k * 1e-3, 1e-3)
        out.append(plant.x())

    results = [[], []]
    threads = [threading.Thread(target=work, args=(make_plant(fmu213), D, results[i]))
               for i, D in enumerate((0.1, 0.2345))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i, D in enumerate((0.1, 0.2345)):
        seq = []
        work(make_plant(fmu213), D, seq)
        assert seq[0].tobytes() == results[i][0].tobytes()


def test_no_fatal_status_anywhere():
    """Fatal is never returned: no fmi2Fatal in any return statement of the sources."""
    from fmus.build import PLANT_DIR

    for path in PLANT_DIR.glob("*.c"):
        text = path.read_text()
        assert "return fmi2Fatal" not in text, path.name
        assert struct.calcsize("=i") == 4
