"""Every bad parameter or argument is refused by the core with a message naming it.

Values go through the binding unchecked, so these messages come from the C validation
(``fmus/controller/params.c``); a few checks that the binding cannot reach (kind codes,
NULL pointers) call ``ctrl_create`` directly. A refused call leaves the controller as it
was.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from core_support import twin
from support.systems import paper_system

from fmus.controller import CompiledController, library_path
from fmus.controller.compiled import _library, _Params
from swdelay.errors import ConfigurationError, DimensionError


@pytest.fixture(scope="module")
def paper():
    return paper_system()


def _u1(paper, **overrides):
    kwargs = dict(A_bar=paper.A_bar, B_bar=paper.B_bar, K_bar=paper.K_bar, delay=paper.D,
                  h=paper.h, tau_d=paper.tau_d)
    kwargs.update(overrides)
    return CompiledController("U1", paper.A, paper.B, **kwargs)


def _with(arr, index, value):
    out = np.array(arr, dtype=float)
    out[index] = value
    return out


@pytest.mark.parametrize("overrides,match", [
    ({"h": 0.0}, r"h = 0 must be a finite number > 0"),
    ({"h": -1e-3}, r"h = -0.001 must be a finite number > 0"),
    ({"h": float("nan")}, r"h = nan must be a finite number > 0"),
    ({"delay": 1.0005}, r"delay = 1.0005 is not a multiple of the step h = 0.001"),
    ({"delay": -1.0}, r"delay = -1 must be a finite number > 0"),
    ({"delay": float("inf")}, r"delay = inf must be a finite number > 0"),
    ({"delay": 1e5}, r"delay = 100000 is 1e\+08 steps of h = 0.001; at most 10000000"),
    ({"tau_d": 0.9004}, r"tau_d = 0.9004 is not a multiple of the step h"),
    ({"tau_d": 0.0}, r"tau_d = 0 must be a finite number > 0"),
    ({"tau_d": None}, r"tau_d: required by U1 with use_dwell_time"),
    ({"history": "published"}, r"true_delay: required by history = published"),
    ({"history": "published", "true_delay": 1.00005},
     r"true_delay = 1.00005 is not a multiple of the step h"),
    ({"A_bar": np.full((2, 2), np.nan)}, r"A_bar\[1,1\] = nan must be a finite number"),
    ({"B_bar": [[0.0], [np.inf]]}, r"B_bar\[2,1\] = inf must be a finite number"),
    ({"K_bar": [[1.0, np.nan]]}, r"K_bar\[1,2\] = nan must be a finite number"),
])
def test_bad_u1_parameter(paper, overrides, match):
    with pytest.raises(ConfigurationError, match=match):
        _u1(paper, **overrides)


def test_bad_mode_matrices(paper):
    with pytest.raises(ConfigurationError, match=r"A\[2,1,2\] = nan must be a finite number"):
        _u1(paper).__class__("U1", _with(paper.A, (1, 0, 1), np.nan), paper.B,
                             A_bar=paper.A_bar, B_bar=paper.B_bar, K_bar=paper.K_bar,
                             delay=1.0, h=1e-3, tau_d=0.9)
    with pytest.raises(ConfigurationError, match=r"B\[3,2,1\] = inf must be a finite number"):
        CompiledController("U2", paper.A, _with(paper.B, (2, 1, 0), np.inf), paper.K,
                           delay=1.0, h=1e-3, tau_d=0.9)
    with pytest.raises(ConfigurationError, match=r"K\[1,1,2\] = nan must be a finite number"):
        CompiledController("exact", paper.A, paper.B, _with(paper.K, (0, 0, 1), np.nan),
                           delay=1.0, h=1e-3, signal=paper.signal)


@pytest.mark.parametrize("n,m,p,match", [
    (65, 1, 1, r"n = 65 states is outside 1..64"),
    (2, 17, 1, r"m = 17 inputs is outside 1..16"),
    (2, 1, 65, r"p = 65 modes is outside 1..64"),
])
def test_sizes_out_of_range(n, m, p, match):
    A, B, K = np.zeros((p, n, n)), np.zeros((p, n, m)), np.zeros((p, m, n))
    with pytest.raises(DimensionError, match=match):
        CompiledController("state-feedback", A, B, K, h=0.1)


def test_tables_over_the_memory_cap():
    n, m = 64, 16
    A, B, K = np.zeros((1, n, n)), np.zeros((1, n, m)), np.zeros((1, m, n))
    with pytest.raises(DimensionError, match=r"needs .* bytes of tables; the limit is"):
        CompiledController("exact", A, B, K, delay=1e6 * 1e-3, h=1e-3,
                           signal=type("S", (), {"instants": np.zeros(1), "modes": [1]})())


def test_shapes_checked_before_values(paper):
    with pytest.raises(DimensionError, match=r"K: shape \(3, 2, 2\); expected \(3, 1, 2\)"):
        CompiledController("U2", paper.A, paper.B, np.zeros((3, 2, 2)), delay=1.0, h=1e-3,
                           tau_d=0.9)
    with pytest.raises(DimensionError, match=r"A, B: shapes"):
        CompiledController("U2", paper.A[:, :1], paper.B, paper.K, delay=1.0, h=1e-3)
    with pytest.raises(ConfigurationError, match=r"kind: 'U3' is not one of"):
        CompiledController("U3", paper.A, paper.B, paper.K, h=1e-3)
    with pytest.raises(ConfigurationError, match=r"discretization: 'euler' is not one of"):
        CompiledController("U2", paper.A, paper.B, paper.K, delay=1.0, h=1e-3, tau_d=0.9,
                           discretization="euler")


def test_direct_max(paper):
    with pytest.raises(ConfigurationError, match=r"direct_max = -2 must be -1 \(running sums\)"):
        _u1(paper, direct_max=-2)
    with pytest.raises(ConfigurationError, match=r"direct_max: expected an integer, got 1.5"):
        _u1(paper, direct_max=1.5)


def test_single_mode_number(paper):
    with pytest.raises(ConfigurationError, match=r"mode = 4 is not a mode number in 1..3"):
        CompiledController("single-mode", paper.A, paper.B, paper.K, delay=1.0, h=1e-3,
                           mode=4)


class _Signal:
    def __init__(self, instants, modes):
        self.instants, self.modes = np.asarray(instants, dtype=float), np.asarray(modes)


@pytest.mark.parametrize("instants,modes,match", [
    ([0.0, 1.0, 1.0], [1, 2, 3], r"signal.instants\[3\] = 1 is not after the previous"),
    ([0.0, np.nan], [1, 2], r"signal.instants\[2\] = nan must be finite"),
    ([0.0, 1.0], [1, 4], r"signal.modes\[2\] = 4 is outside 1..3"),
    ([], [], r"signal: 0 entries; expected 1.."),
])
def test_bad_signal_table(paper, instants, modes, match):
    with pytest.raises((ConfigurationError, DimensionError), match=match):
        CompiledController("exact", paper.A, paper.B, paper.K, delay=1.0, h=1e-3,
                           signal=_Signal(instants, modes))


def test_signal_off_grid_or_late(paper):
    with pytest.raises(ConfigurationError, match=r"switching instant 0.0005 is not on the grid"):
        CompiledController("exact", paper.A, paper.B, paper.K, delay=1.0, h=1e-3,
                           signal=_Signal([0.0, 0.0005], [1, 2]))
    c = CompiledController("exact", paper.A, paper.B, paper.K, delay=1.0, h=1e-3,
                           signal=_Signal([0.0, 1.0], [1, 2]))
    with pytest.raises(ConfigurationError, match=r"first instant 0 is after t0 = -1"):
        c.reset(-1.0)


def test_bad_step_and_reset_arguments_leave_the_controller_unchanged(paper):
    py = paper.python("U1")
    c, ref = twin(py), twin(py)
    x = np.array([0.3, -0.2])
    c(0.0, x, 1)
    ref(0.0, x, 1)
    bad_calls = [
        (lambda: c(1e-3, np.array([np.nan, 0.0]), 1),
         r"x at t = 0.001: entry \[2\] is 0|x at t = 0.001: entry \[1\] is nan"),
        (lambda: c(1e-3, x, 0), r"sigma = 0 at t = 0.001 is out of range; modes are 1..3"),
        (lambda: c(1e-3, x, 4), r"sigma = 4 at t = 0.001 is out of range"),
        (lambda: c(1e-3, x, 1.5), r"sigma at t = 0.001: expected an integer mode"),
        (lambda: c(3e-3, x, 1), r"k = 3 but the next call must be at k = 1"),
        (lambda: c(0.0, x, 1), r"k = 0 but the next call must be at k = 1"),
        (lambda: c(1.5e-3, x, 1), r"t = 0.0015 is not a grid point"),
        (lambda: c(1e-3, np.zeros(3), 1), r"x at t = 0.001: shape \(3,\); expected \(2,\)"),
        (lambda: c.reset(float("inf")), r"t0 = inf is not finite"),
        (lambda: c.reset(0.0, x0=[np.nan, 1.0]), r"x0\[1\] = nan must be a finite number"),
        (lambda: c.reset(0.0, u_history=[np.inf]), r"u_history\[1\] = inf must be a finite"),
    ]
    for call, match in bad_calls:
        with pytest.raises((ConfigurationError, DimensionError), match=match):
            call()
    for k in range(1, 40):
        xk = np.array([np.sin(k), np.cos(k)])
        assert np.array_equal(c(k * 1e-3, xk, 2), ref(k * 1e-3, xk, 2))
        assert np.array_equal(c.prediction, ref.prediction)


def test_exact_predictor_refuses_a_sigma_that_contradicts_its_signal(paper):
    c = twin(paper.python("exact"))
    first = int(paper.signal.modes[0])
    wrong = 1 + first % 3
    with pytest.raises(ConfigurationError, match=rf"sigma = {wrong} at t = 0 but the signal "
                                                 rf"given to the exact predictor has mode "
                                                 rf"{first} there"):
        c(0.0, np.zeros(2), wrong)


def test_checks_the_binding_cannot_reach():
    """kind codes and NULL pointers, straight through ctrl_create."""
    lib = _library(str(library_path()))
    buf = ctypes.create_string_buffer(512)
    handle = ctypes.c_void_p()
    par = _Params(kind=7, n=2, m=1, p=1, h=0.1)
    assert lib.ctrl_create(ctypes.byref(par), ctypes.byref(handle), buf, 512) == 1
    assert b"kind = 7 is not one of" in buf.value
    par = _Params(kind=0, n=2, m=1, p=1, h=0.1)          # A, B, K are NULL
    assert lib.ctrl_create(ctypes.byref(par), ctypes.byref(handle), buf, 512) == 1
    assert buf.value == b"A: missing (NULL pointer)"
    assert handle.value is None
    assert lib.ctrl_create(None, ctypes.byref(handle), buf, 512) == 1
    assert buf.value == b"params: missing (NULL pointer)"
