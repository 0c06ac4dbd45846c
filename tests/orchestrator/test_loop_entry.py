"""The Python loop's two shortcuts change no number and no call.

- swdelay's controllers are stepped through ``Controller.loop_call`` and
  ``loop_prediction`` (no checks of what the loop guarantees, u and P as computed): the
  recording is bitwise that of the public protocol (``controller(t, x, sigma)``,
  ``controller.prediction``), which a proxy exposing only the protocol forces; a class
  that overrides ``__call__`` keeps the public call.
- The FMI traffic between two controller calls is one call of ``swd_loop_advance``
  (``fmus/loop/loop.c``): against the three calls from Python (the path without a C
  compiler) the recording is bitwise equal, and the C function makes the same FMI calls in
  the same order with the same arguments and stops at, and names, the first failing one.
"""

import ctypes

import numpy as np
import pytest

from controllers.predictors import AveragePredictor
from orchestrator.engine import Loop
from orchestrator.fmi_glue import ADVANCE_CALLS, LoopCalls, loop_advance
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


def test_without_a_compiler_the_loop_makes_the_three_calls_and_records_the_same(
        paper, paper_sim, monkeypatch):
    import fmus.loop

    with_c = _run(paper_sim, paper, paper.controller("U2")).df.to_numpy()

    def no_compiler():
        raise FMUError("C compiler 'gcc' not found")

    monkeypatch.setattr(fmus.loop, "library_path", no_compiler)
    without = _run(paper_sim, paper, paper.controller("U2")).df.to_numpy()
    assert np.array_equal(with_c, without, equal_nan=True)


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


def _c_advance(fake):
    """``swd_loop_advance`` of the real library, with the fake's functions."""
    from fmus.loop import library_path

    lib = ctypes.CDLL(str(library_path()))
    out_vr = (ctypes.c_uint * 3)(7, 8, 9)
    u_vr = (ctypes.c_uint * 1)(4)
    address = lambda f: ctypes.cast(f, ctypes.c_void_p).value  # noqa: E731
    loop = Loop(component=0x1234, get_real=address(fake.get_real),
                set_real=address(fake.set_real), set_int=0, do_step=address(fake.do_step),
                out_vr=ctypes.addressof(out_vr), n_x=2, n_ud=1, u_vr=ctypes.addressof(u_vr),
                m=1)
    lib.swd_loop_advance.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                                     ctypes.c_double, ctypes.c_void_p]
    keep = (lib, loop, out_vr, u_vr)
    return lambda u, t, h, out: lib.swd_loop_advance(ctypes.addressof(loop), u, t, h, out), keep


def _python_advance(fake):
    """The three calls from Python (the path without a compiler), on the fake."""
    funcs = [ctypes.cast(f, ctypes.c_void_p).value for f in (fake.get_real, fake.set_real,
                                                              fake.do_step)]
    values = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                              ctypes.c_void_p)
    step = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                            ctypes.c_int)
    out_vr = (ctypes.c_uint * 3)(7, 8, 9)
    u_vr = (ctypes.c_uint * 1)(4)
    calls = LoopCalls(values(funcs[0]), values(funcs[1]), None, step(funcs[2]), 0x1234)
    advance, handle, _ = loop_advance(None, calls, 2, True, ctypes.addressof(out_vr), 3, 2,
                                      ctypes.addressof(u_vr), 1)
    keep = (out_vr, u_vr, calls)
    return lambda u, t, h, out: advance(handle, u, t, h, out), keep


@pytest.mark.parametrize("make", [_c_advance, _python_advance], ids=["C", "Python"])
def test_advance_makes_the_loops_three_calls_in_order(make):
    fake = FakeFMU({})
    advance, _keep = make(fake)
    u, out = np.array([0.5]), np.zeros(3)
    assert advance(u.ctypes.data, 2.0, 0.25, out.ctypes.data) == 0
    assert fake.log == [("fmi2SetReal", 0x1234, [4], 0.5),
                        ("fmi2DoStep", 0x1234, 2.0, 0.25, 1),
                        ("fmi2GetReal", 0x1234, [7, 8, 9])]
    assert out.tolist() == [10 * 0.5 + 2.25, 1.0, -0.5]


@pytest.mark.parametrize("make", [_c_advance, _python_advance], ids=["C", "Python"])
@pytest.mark.parametrize("failing, status, calls_made", [
    ("fmi2SetReal", 3, 1), ("fmi2DoStep", 4, 2), ("fmi2GetReal", 3, 3), ("fmi2DoStep", 1, 3)])
def test_advance_stops_at_the_first_failing_call_and_names_it(make, failing, status,
                                                              calls_made):
    fake = FakeFMU({failing: status})
    advance, _keep = make(fake)
    u, out = np.array([0.5]), np.zeros(3)
    code = advance(u.ctypes.data, 0.0, 0.1, out.ctypes.data)
    assert len(fake.log) == calls_made
    if status <= 1:                                # a warning is no failure
        assert code == 0
    else:
        assert code & 255 == status and ADVANCE_CALLS[2][code >> 8] == failing
