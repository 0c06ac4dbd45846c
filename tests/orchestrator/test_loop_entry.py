"""The Python loop's two shortcuts change no number and no call.

- swdelay's controllers are stepped through ``Controller.loop_call`` and
  ``loop_prediction`` (no checks of what the loop guarantees, u and P as computed): the
  recording is bitwise that of the public protocol (``controller(t, x, sigma)``,
  ``controller.prediction``), which a proxy exposing only the protocol forces; a class
  that overrides ``__call__`` keeps the public call, an overridden ``predict`` is what
  is recorded, and a controller off the loop's h or a signal with float modes take the
  public call.
- The work between two controller calls -- the finiteness of row k, set u_k, doStep, the
  clock, the read of row k + 1 -- is one call of ``swd_loop_advance``
  (``fmus/loop/loop.c``): against the same work from Python (the path without a C
  compiler, and the traced one) the recording is bitwise equal; on the real FMU a failing
  call, whichever, is named at the time the old loop named it, and a timeout stops after
  the step and before the read; against fake FMI functions the C and the Python
  functions make the same calls in the same order with the same arguments.
"""

import ctypes

import numpy as np
import pytest

from controllers.predictors import AveragePredictor
from orchestrator.fmi_glue import (
    ADVANCE_CALLS,
    ADVANCE_NONFINITE,
    ADVANCE_TIMEOUT,
    LoopCalls,
    loop_advance,
)
from swdelay.errors import FMUError

H = 1e-3
T = 3.0


class PublicOnly:
    """The controller protocol and nothing else: the loop must use the public call."""

    def __init__(self, inner):
        self._inner = inner
        for name in ("n_states", "n_inputs", "n_modes", "h", "delay"):
            setattr(self, name, getattr(inner, name))

    def reset(self, t0=0.0, x0=None, u_history=None):
        self._inner.reset(t0, x0=x0, u_history=u_history)

    def __call__(self, t, x, sigma):
        return self._inner(t, x, sigma)

    @property
    def tau(self):
        return self._inner.tau

    @property
    def prediction(self):
        return self._inner.prediction

    def describe(self):
        return self._inner.describe()


def _run(sim, scenario, controller):
    return sim.run(controller, scenario.signal(), H, T, start_values=scenario.start_values())


@pytest.mark.parametrize("law", ["U1", "U2", "exact"])
@pytest.mark.parametrize("overrides", [{}, {"controller.discretization": "compat"}])
def test_the_loop_entry_records_the_numbers_of_the_public_call(paper, paper_sim, law,
                                                               overrides):
    scenario = paper.with_overrides(overrides) if overrides else paper
    fast = scenario.controller(law)
    calls = []
    entry = fast.loop_call
    fast.loop_call = lambda k, x, sigma: calls.append(k) or entry(k, x, sigma)
    runs = [_run(paper_sim, scenario, c) for c in (fast, PublicOnly(scenario.controller(law)))]
    assert [r.status for r in runs] == ["ok", "ok"]
    assert calls == list(range(round(T / H) + 1))          # the entry was taken
    a, b = (r.df.to_numpy() for r in runs)
    assert np.array_equal(a, b, equal_nan=True)


def test_the_loop_entry_on_the_numpy_path_records_the_same(paper, paper_sim):
    fast, reference = paper.controller("U1"), PublicOnly(paper.controller("U1"))
    fast._floats = fast._stacked = None          # the path of large problems
    reference._inner._floats = reference._inner._stacked = None
    a, b = (_run(paper_sim, paper, c).df.to_numpy() for c in (fast, reference))
    assert np.array_equal(a, b, equal_nan=True)


def test_a_class_overriding_call_keeps_the_public_call(paper, paper_sim):
    seen = []

    class Logged(AveragePredictor):
        def __call__(self, t, x, sigma):
            seen.append(t)
            return super().__call__(t, x, sigma)

    logged = paper.controller("U1")
    logged.__class__ = Logged
    res = _run(paper_sim, paper, logged)
    assert res.status == "ok" and len(seen) == round(T / H) + 1
    reference = _run(paper_sim, paper, paper.controller("U1"))
    assert np.array_equal(res.df.to_numpy(), reference.df.to_numpy(), equal_nan=True)


@pytest.mark.parametrize("law", ["U1", "exact"])
def test_an_overridden_predict_is_what_the_loop_records(paper, paper_sim, law):
    controller = paper.controller(law)

    class Fixed(type(controller)):
        def predict(self):
            return np.array([42.0, -42.0])

    controller.__class__ = Fixed
    res = _run(paper_sim, paper, controller)
    assert res.status == "ok"
    assert np.all(res.df["P[1]"] == 42.0) and np.all(res.df["P[2]"] == -42.0)


def test_a_controller_off_the_loops_grid_is_checked_by_its_public_call(paper, paper_sim):
    from swdelay.errors import ConfigurationError

    controller = paper.controller("U1")
    controller.h = H * (1 + 5e-10)          # accepted up front (relative 1e-9) ...
    controller.loop_call = None             # ... but never stepped by the entry
    with pytest.raises(ConfigurationError, match=r"t = 2.001 is not a grid point"):
        _run(paper_sim, paper, controller)


def test_float_modes_take_the_public_call_which_coerces_them(paper, paper_sim):
    from orchestrator.signals import SwitchingSignal

    class FloatModes:
        """A duck-typed signal whose grid modes are floats."""

        def __init__(self, signal):
            self.instants, self.modes, self._signal = signal.instants, signal.modes, signal

        def modes_on_grid(self, h, n):
            return self._signal.modes_on_grid(h, n).astype(float)

    signal = paper.signal()
    assert isinstance(signal, SwitchingSignal)
    runs = [paper_sim.run(paper.controller("U2"), s, H, T, start_values=paper.start_values())
            for s in (FloatModes(signal), signal)]
    assert [r.status for r in runs] == ["ok", "ok"]
    assert np.array_equal(runs[0].df["u[1]"].to_numpy(), runs[1].df["u[1]"].to_numpy())


def test_grid_modes_of_the_wrong_length_are_one_error(paper, paper_sim):
    from swdelay.errors import ConfigurationError

    class Short:
        instants, modes = np.array([0.0]), np.array([1])

        def modes_on_grid(self, h, n):
            return np.ones(n, dtype=np.int64)

    with pytest.raises(ConfigurationError, match=r"signal: modes_on_grid gave shape \(10,\) "
                                                 r"for the 11 grid points"):
        paper_sim.run(paper.controller("U1"), Short(), H, 0.01,
                      start_values=paper.start_values())


@pytest.mark.parametrize("value, match", [(1.5, r"signal: mode 1.5 on the grid is not an "
                                                  r"integer"),
                                           (np.nan, r"signal: mode nan on the grid"),
                                           (0, r"signal: mode 0 on the grid; modes are "
                                               r"1-based")])
def test_grid_modes_that_are_not_modes_are_one_error(paper, paper_sim, value, match):
    from swdelay.errors import ConfigurationError

    class Odd:
        instants, modes = np.array([0.0]), np.array([1])

        def modes_on_grid(self, h, n):
            out = np.ones(n + 1, dtype=float if value != 0 else np.int64)
            out[3] = value
            return out

    with pytest.raises(ConfigurationError, match=match):
        paper_sim.run(paper.controller("U1"), Odd(), H, 0.01,
                      start_values=paper.start_values())


def _spy_advance(monkeypatch):
    """Record the :class:`Advance` every run of the loop gets."""
    import orchestrator.cosim as cosim

    seen = []

    def spy(*args):
        traffic = loop_advance(*args)
        seen.append(traffic)
        return traffic

    monkeypatch.setattr(cosim, "loop_advance", spy)
    return seen


def test_without_a_compiler_the_loop_makes_the_three_calls_and_records_the_same(
        paper, paper_sim, monkeypatch):
    import fmus.loop

    seen = _spy_advance(monkeypatch)
    with_c = _run(paper_sim, paper, paper.controller("U2")).df.to_numpy()

    def no_compiler():
        raise FMUError("C compiler 'gcc' not found")

    monkeypatch.setattr(fmus.loop, "library_path", no_compiler)
    without = _run(paper_sim, paper, paper.controller("U2")).df.to_numpy()
    assert [t.handle != 0 for t in seen] == [True, False]      # C, then Python
    assert np.array_equal(with_c, without, equal_nan=True)


# -- a failing FMI call, a timeout: the same call sequence, rows, t and message ------------

NAMES = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep")


def _counting_sim(paper_fmu, path, monkeypatch, fail=None):
    """A CoSimulation whose FMU's loop functions count their calls (and the ``fail =
    (name, n)``-th call of ``name`` returns fmi2Error); ``path`` is "C", "Python" (no
    compiler) or "traced" (fmpy's wrappers)."""
    import fmus.loop
    from orchestrator.cosim import CoSimulation

    if path == "Python":
        monkeypatch.setattr(fmus.loop, "library_path",
                            lambda: (_ for _ in ()).throw(FMUError("no compiler")))
    sim = CoSimulation(paper_fmu, fmi_call_logger=(lambda line: None) if path == "traced"
                       else None)
    counts = dict.fromkeys(NAMES, 0)
    make = sim._instance

    def instance():
        fmu = make()
        keep = []
        for name in NAMES:
            raw = fmu._functions[name]

            def wrapped(*args, _raw=raw, _name=name):
                counts[_name] += 1
                if fail == (_name, counts[_name]):
                    return 3
                return _raw(*args)

            f = ctypes.CFUNCTYPE(raw.restype, *raw.argtypes)(wrapped)
            f.argnames, f.argtypes, f.restype = raw.argnames, raw.argtypes, raw.restype
            keep.append(f)
            fmu._functions[name] = f
        fmu._counting = keep
        return fmu

    monkeypatch.setattr(sim, "_instance", instance)
    return sim, counts


PATHS = ["C", "Python", "traced"]


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("name, nth, t_fail, rows", [
    # x(t_0) is read twice, so the 7th read is row 5, made after the step from t = 0.004
    ("fmi2GetReal", 7, 0.005, 5),
    ("fmi2SetReal", 6, 0.004, 5),      # u_4, after the start values' one fmi2SetReal
    ("fmi2DoStep", 5, 0.004, 5)])
def test_a_failing_call_is_named_at_its_time_whichever_path(paper, paper_fmu, monkeypatch, path,
                                                            name, nth, t_fail, rows):
    sim, counts = _counting_sim(paper_fmu, path, monkeypatch, fail=(name, nth))
    with sim:
        res = sim.run(paper.controller("U1"), paper.signal(), H, 0.02,
                      start_values=paper.start_values())
    assert res.status == "fmu_error"
    assert res.message.startswith(f"{name} failed with status 3 (error). at t = {t_fail:g}")
    assert len(res.df) == rows and counts[name] == nth


@pytest.mark.parametrize("path", PATHS)
def test_a_timeout_stops_after_the_step_before_the_next_read(paper, paper_fmu, monkeypatch,
                                                             path):
    sim, counts = _counting_sim(paper_fmu, path, monkeypatch)
    with sim:
        res = sim.run(paper.controller("U1"), paper.signal(), H, 1.0,
                      start_values=paper.start_values(), timeout=1e-9)
    assert res.status == "timeout" and res.message == ("wall-clock limit 1e-09 s reached at "
                                                        "t = 0.001")
    # read x(t_0) twice, set u_0 (after the start values' one set), one step, then the
    # clock: no read of x(t_1)
    assert len(res.df) == 1 and counts == {"fmi2GetReal": 2, "fmi2SetReal": 2,
                                           "fmi2DoStep": 1}


# -- swd_loop_advance against fake FMI functions ------------------------------------------
_VALUES = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint),
                           ctypes.c_size_t, ctypes.POINTER(ctypes.c_double))
_STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                         ctypes.c_int)


class FakeFMU:
    """fmi2SetReal / fmi2DoStep / fmi2GetReal that log their arguments and return the
    status given for them (x(t + h) = 10 * u + t, u_delayed = -u)."""

    def __init__(self, statuses):
        self.log, self.statuses, self.u = [], statuses, 0.0
        self.set_real = _VALUES(self._set)
        self.do_step = _STEP(self._step)
        self.get_real = _VALUES(self._get)
        self.t = 0.0

    def _set(self, comp, vr, n, values):
        self.u = values[0]
        self.log.append(("fmi2SetReal", comp, [vr[i] for i in range(n)], values[0]))
        return self.statuses.get("fmi2SetReal", 0)

    def _step(self, comp, t, h, flag):
        self.t = t + h
        self.log.append(("fmi2DoStep", comp, t, h, flag))
        return self.statuses.get("fmi2DoStep", 0)

    def _get(self, comp, vr, n, values):
        values[0], values[1], values[2] = 10 * self.u + self.t, 1.0, -self.u
        self.log.append(("fmi2GetReal", comp, [vr[i] for i in range(n)]))
        return self.statuses.get("fmi2GetReal", 0)


T0, STEP = 2.0, 0.25


def _c_advance(fake, limit=None, t0=T0, h=STEP, rows=3):
    """``swd_loop_advance`` of the real library on a recording [x1 x2 | ud | u] of
    ``rows`` rows, with the fake's functions, called through the extension module."""
    from fmus.loop import extension_module

    call, block, keep = _c_advance_by_any_call(fake, limit, t0, h, rows)
    assert keep[0].call is extension_module().advance
    return call, block, keep


def _cffi_advance(fake, limit=None, t0=T0, h=STEP, rows=3):
    """The same C function called through cffi (the path without Python's headers)."""
    import fmus.loop

    def no_headers():
        raise FMUError("Python's headers are not in /nowhere (no Python.h)")

    real, fmus.loop.extension_module = fmus.loop.extension_module, no_headers
    try:
        call, block, keep = _c_advance_by_any_call(fake, limit, t0, h, rows)
    finally:
        fmus.loop.extension_module = real
    assert keep[0].call is not real().advance
    return call, block, keep


def _c_advance_by_any_call(fake, limit, t0, h, rows):
    from fmus.loop import library_path

    out_vr = (ctypes.c_uint * 3)(7, 8, 9)
    u_vr = (ctypes.c_uint * 1)(4)
    calls = LoopCalls(None, None, None, None, 0x1234)
    block = np.zeros((rows, 4))
    fmu = type("Slave", (), {"component": 0x1234,
                             "_functions": {"fmi2GetReal": fake.get_real,
                                           "fmi2SetReal": fake.set_real,
                                           "fmi2SetInteger": fake.set_real,
                                           "fmi2DoStep": fake.do_step}})()
    assert library_path().is_file()
    traffic = loop_advance(fmu, calls, 2, False, ctypes.addressof(out_vr), 3, 2,
                           ctypes.addressof(u_vr), 1, block, 3, t0, h, limit)
    assert traffic.handle != 0                     # the C function
    return (lambda k: traffic.call(traffic.handle, k)), block, (traffic, out_vr, u_vr)


def _python_advance(fake, limit=None, t0=T0, h=STEP, rows=3):
    """The same from Python (the path without a compiler, or traced), on the fake."""
    funcs = [ctypes.cast(f, ctypes.c_void_p).value for f in (fake.get_real, fake.set_real,
                                                              fake.do_step)]
    values = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                              ctypes.c_void_p)
    step = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                            ctypes.c_int)
    out_vr = (ctypes.c_uint * 3)(7, 8, 9)
    u_vr = (ctypes.c_uint * 1)(4)
    calls = LoopCalls(values(funcs[0]), values(funcs[1]), None, step(funcs[2]), 0x1234)
    block = np.zeros((rows, 4))
    traffic = loop_advance(None, calls, 2, True, ctypes.addressof(out_vr), 3, 2,
                           ctypes.addressof(u_vr), 1, block, 3, t0, h, limit)
    assert traffic.handle == 0
    return (lambda k: traffic.call(traffic.handle, k)), block, (out_vr, u_vr, calls)


MAKERS = pytest.mark.parametrize("make", [_c_advance, _cffi_advance, _python_advance],
                                 ids=["C", "C through cffi", "Python"])


@MAKERS
def test_advance_makes_the_loops_three_calls_in_order(make):
    fake = FakeFMU({})
    advance, block, _keep = make(fake)
    block[0] = [1.0, 2.0, 0.0, 0.5]
    assert advance(0) == 0
    assert fake.log == [("fmi2SetReal", 0x1234, [4], 0.5),
                        ("fmi2DoStep", 0x1234, T0, STEP, 1),
                        ("fmi2GetReal", 0x1234, [7, 8, 9])]
    assert block[1].tolist() == [10 * 0.5 + T0 + STEP, 1.0, -0.5, 0.0]
    block[1, 3] = -1.5
    assert advance(1) == 0
    assert fake.log[3] == ("fmi2SetReal", 0x1234, [4], -1.5)
    assert block[2, :3].tolist() == [10 * -1.5 + T0 + 1 * STEP + STEP, 1.0, 1.5]


@MAKERS
def test_advance_steps_from_t0_plus_k_h_as_the_loop_has_it(make):
    t0, h = 0.37, 1e-3
    # grid points where t0 + k h differs from a running sum t0 + h + h + ..., so that the
    # test tells the two apart
    running, ks = t0, []
    for k in range(1, 3000):
        running += h
        if running != t0 + k * h and len(ks) < 3:
            ks.append(k)
    assert len(ks) == 3
    fake = FakeFMU({})
    advance, block, _keep = make(fake, t0=t0, h=h, rows=3001)
    for k in ks:
        assert advance(k) == 0
    assert [call[2] for call in fake.log if call[0] == "fmi2DoStep"] == [t0 + k * h
                                                                        for k in ks]


@MAKERS
@pytest.mark.parametrize("failing, status, calls_made", [
    ("fmi2SetReal", 3, 1), ("fmi2DoStep", 4, 2), ("fmi2GetReal", 3, 3), ("fmi2DoStep", 1, 3)])
def test_advance_stops_at_the_first_failing_call_and_names_it(make, failing, status,
                                                              calls_made):
    fake = FakeFMU({failing: status})
    advance, _block, _keep = make(fake)
    code = advance(0)
    assert len(fake.log) == calls_made
    if status <= 1:                                # a warning is no failure
        assert code == 0
    else:
        assert code & 255 == status and ADVANCE_CALLS[2][code >> 8] == failing


@MAKERS
def test_advance_checks_the_clock_after_the_step_and_before_the_read(make):
    fake = FakeFMU({})
    advance, _block, _keep = make(fake, limit=-1.0)      # the deadline has passed
    assert advance(0) == ADVANCE_TIMEOUT
    assert [call[0] for call in fake.log] == ["fmi2SetReal", "fmi2DoStep"]
    fake = FakeFMU({})
    advance, _block, _keep = make(fake, limit=60.0)
    assert advance(0) == 0 and len(fake.log) == 3


@MAKERS
@pytest.mark.parametrize("entry", [0, 1, 2, 3])
def test_a_non_finite_row_is_refused_before_any_call(make, entry):
    fake = FakeFMU({})
    advance, block, _keep = make(fake)
    block[0] = [1.0, 2.0, 0.0, 0.5]
    block[0, entry] = np.inf if entry % 2 else np.nan
    assert advance(0) == ADVANCE_NONFINITE and fake.log == []


@MAKERS
def test_a_row_whose_sum_overflows_is_still_finite(make):
    fake = FakeFMU({})
    advance, block, _keep = make(fake)
    block[0] = [1e308, 1e308, 1e308, 0.5]
    assert advance(0) == 0 and len(fake.log) == 3


def test_a_traced_wrapper_that_raises_becomes_the_status_it_reports():
    from fmpy.fmi1 import FMICallException

    def failing_step(c, t, h, flag):
        raise FMICallException(function="fmi2DoStep", status=4)

    calls = LoopCalls(lambda *a: 0, lambda *a: 0, None, failing_step, None)
    traffic = loop_advance(None, calls, 2, True, 0, 3, 2, 0, 1, np.zeros((2, 4)), 3, 0.0,
                           0.1, None)
    code = traffic.call(traffic.handle, 0)
    assert code & 255 == 4 and ADVANCE_CALLS[2][code >> 8] == "fmi2DoStep"


def test_a_recording_that_is_not_one_contiguous_float_block_is_refused():
    calls = LoopCalls(None, None, None, None, 0)
    with pytest.raises(ValueError, match="C-contiguous 2-d float64"):
        loop_advance(None, calls, 2, True, 0, 3, 2, 0, 1, np.zeros((4, 8))[:, ::2], 3, 0.0,
                     0.1, None)


def test_a_non_finite_u_delayed_is_named():
    from orchestrator.recording import non_finite_message

    assert non_finite_message(np.ones(2), np.zeros(1), 3, 0.003, np.array([np.nan])) == (
        "the FMU returned a non-finite u_delayed [nan] at t = 0.003 (step 3)")
    assert non_finite_message(np.ones(2), np.zeros(1), 3, 0.003, np.zeros(1)) == ""


def _outcome(sim, scenario, controller):
    """What a run gives: its recording, or the exception it raises (type and message)."""
    try:
        res = _run(sim, scenario, controller)
    except Exception as exc:  # noqa: BLE001 - the exception is the outcome compared
        return type(exc).__name__, str(exc)
    return res.status, res.message, res.df.to_numpy().tobytes()


@pytest.mark.parametrize(("u", "tau"), [
    ([0.1, 0.2], None), ([], None), ([None], None), (["0.25"], None), ([np.float32(0.25)], None),
    ([1], None), ([True], None), ([[0.1]], None), ((0.25,), None), (np.array([0.25]), None),
    ([0.25], "none"), ([0.25], "0.5"), ([0.25], np.float64(0.5)), ([0.25], 1), ([0.25], True)])
def test_whatever_a_step_returns_the_entry_stores_as_the_public_call(paper, paper_sim, u, tau):
    """The entry stores one float u and a float tau through memoryviews; anything else
    (a wrong length, another type) takes NumPy's store, so a subclass's step gives the
    public call's outcome: the same numbers, or the same error."""
    base = type(paper.controller("U1"))

    class Odd(base):
        def step(self, k, x, sigma):
            super().step(k, x, sigma)
            if tau is not None:
                self.tau = None if tau == "none" else tau
            return u

    fast, public = paper.controller("U1"), paper.controller("U1")
    fast.__class__ = public.__class__ = Odd
    got = _outcome(paper_sim, paper, fast)
    assert got == _outcome(paper_sim, paper, PublicOnly(public))
    if type(u) is list and len(u) == 2:
        assert got[0] == "ValueError"           # a wrong length is refused, not cut short


def test_the_extension_module_refuses_bad_types_a_null_handle_and_a_negative_k():
    """What it checks (like the cffi call, it trusts the loop with the address)."""
    from fmus.loop import extension_module

    advance = extension_module().advance
    with pytest.raises(TypeError, match=r"advance\(handle, k\) takes 2 arguments \(1 given\)"):
        advance(1)
    with pytest.raises(ValueError, match="the handle is a null address"):
        advance(0, 1)
    with pytest.raises(ValueError, match="grid index -1 is negative"):
        advance(1, -1)
    with pytest.raises(TypeError):
        advance("x", 1)


def test_without_python_headers_the_extension_is_not_built_and_the_loop_uses_cffi(
        paper, paper_sim, monkeypatch, tmp_path):
    """No Python.h: ``extension_module`` names the directory it looked in, nothing is
    compiled, and the loop's C call goes through cffi with the same recording."""
    import fmus.loop.build as build

    seen = _spy_advance(monkeypatch)
    real = build.extension_module().advance
    with_extension = _run(paper_sim, paper, paper.controller("U1")).df.to_numpy()
    monkeypatch.setattr(build, "_module", [])
    monkeypatch.setattr(build, "_python_headers", lambda: (str(tmp_path), ".so"))
    monkeypatch.setenv("SWDELAY_CACHE", str(tmp_path / "cache"))
    with pytest.raises(FMUError, match=f"Python's headers are not in {tmp_path} "
                                       r"\(no Python.h\)"):
        build.extension_module()
    through_cffi = _run(paper_sim, paper, paper.controller("U1")).df.to_numpy()
    assert not list(tmp_path.rglob("swdelay_advance*"))
    first, second = (t.call for t in seen)
    assert first is real and second is not real and seen[1].handle
    assert np.array_equal(with_extension, through_cffi, equal_nan=True)


def test_a_failed_build_is_tried_once_per_process(monkeypatch, tmp_path):
    """A compiler that fails: FMUError with its messages, and the second call raises the
    same error without running the compiler again."""
    import fmus.loop.build as build

    counter = tmp_path / "calls"
    cc = tmp_path / "cc.sh"
    cc.write_text(f"#!/bin/sh\necho x >> {counter}\necho 'cc: broken' >&2\nexit 1\n")
    cc.chmod(0o755)
    monkeypatch.setattr(build, "_module", [])
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("SWDELAY_CACHE", str(tmp_path / "cache"))
    for _ in range(2):
        with pytest.raises(FMUError, match="(?s)compiling the Python loop's extension module "
                                           "failed .*cc: broken"):
            build.extension_module()
    assert counter.read_text().count("x") == 1


def test_a_cache_that_cannot_be_written_falls_back_to_cffi(paper, paper_sim, monkeypatch):
    import fmus.loop.build as build

    seen = _spy_advance(monkeypatch)
    real = build.extension_module().advance
    want = _run(paper_sim, paper, paper.controller("U1")).df.to_numpy()

    def read_only(*_args):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(build, "_module", [])
    monkeypatch.setattr(build, "_python_headers", lambda: (build.sysconfig.get_paths()[
        "include"], ".cpython-test.so"))               # a module not yet in the cache
    monkeypatch.setattr(build, "_compile", read_only)
    with pytest.raises(OSError, match="Read-only file system"):
        build.extension_module()
    got = _run(paper_sim, paper, paper.controller("U1")).df.to_numpy()
    assert seen[0].call is real and seen[1].call is not real
    assert np.array_equal(want, got, equal_nan=True)
