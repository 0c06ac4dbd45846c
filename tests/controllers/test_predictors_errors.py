"""Every validation rule of the controllers, at construction and at call time."""

from __future__ import annotations

import numpy as np
import pytest
import reference as ref

from controllers import (
    AveragePredictor,
    AveragingPredictor,
    ExactPredictor,
    SingleModePredictor,
    StateFeedback,
)
from swdelay.errors import ConfigurationError, DimensionError

A, B, K = ref.PAPER_A, ref.PAPER_B, ref.PAPER_K
A_BAR, B_BAR, K_BAR = ref.PAPER_A_BAR, ref.PAPER_B_BAR, ref.PAPER_K_BAR
COMMON = dict(delay=1.0, h=0.01, tau_d=0.9)


def u1(**kw):
    args = dict(A=A, B=B, A_bar=A_BAR, B_bar=B_BAR, K_bar=K_BAR)
    args.update({k: kw.pop(k) for k in list(kw) if k in args})
    opts = {**COMMON, **kw}
    return AveragePredictor(args["A"], args["B"], args["A_bar"], args["B_bar"],
                            args["K_bar"], **opts)


def u2(**kw):
    args = dict(A=A, B=B, K=K)
    args.update({k: kw.pop(k) for k in list(kw) if k in args})
    return AveragingPredictor(args["A"], args["B"], args["K"], **{**COMMON, **kw})


def exact(signal=None, **kw):
    signal = ref.Signal([0.0, 1.0], [1, 2]) if signal is None else signal
    opts = {"delay": 1.0, "h": 0.01, **kw}
    return ExactPredictor(A, B, K, signal=signal, **opts)


# -- shapes -------------------------------------------------------------------------------

def test_a_not_square():
    with pytest.raises(DimensionError, match=r"A\[1\]"):
        u2(A=np.zeros((3, 2, 3)))


def test_b_rows_mismatch():
    with pytest.raises(DimensionError, match=r"B\[2\]: 3 rows, expected 2"):
        u2(B=[B[0], np.zeros((3, 1)), B[2]])


def test_mode_counts_mismatch():
    with pytest.raises(DimensionError, match="3 A matrices but 2 B matrices"):
        u2(B=B[:2])


def test_k_wrong_shape():
    with pytest.raises(DimensionError, match=r"K\[3\]: 3 columns, expected 2"):
        u2(K=[K[0], K[1], np.zeros((1, 3))])


def test_k_wrong_count():
    with pytest.raises(DimensionError, match="K: 2 gain matrices for 3 modes"):
        u2(K=K[:2])


@pytest.mark.parametrize("field,value,pattern", [
    ("A_bar", np.zeros((2, 3)), r"A_bar: 3 columns, expected 2"),
    ("B_bar", np.zeros((3, 1)), r"B_bar: 3 rows, expected 2"),
    ("K_bar", np.zeros((2, 2)), r"K_bar: 2 rows, expected 1"),
])
def test_average_matrices_shapes(field, value, pattern):
    with pytest.raises(DimensionError, match=pattern):
        u1(**{field: value})


def test_non_finite_entries():
    bad = K.astype(float).copy()
    bad[1, 0, 1] = np.nan
    with pytest.raises(ConfigurationError, match=r"K\[2\]: entry \[1, 2\] is nan"):
        u2(K=bad)
    with pytest.raises(ConfigurationError, match=r"A_bar: entry \[1, 1\] is inf"):
        u1(A_bar=[[np.inf, 0], [0, 1]])


# -- stabilizability and Hurwitz ------------------------------------------------------------

def test_not_stabilizable_names_mode_and_eigenvalue():
    A2 = A.astype(float).copy()
    A2[1] = [[1.5, 0.0], [0.0, -1.0]]
    B2 = B.astype(float).copy()
    B2[1] = [[0.0], [1.0]]
    with pytest.raises(ConfigurationError,
                       match=r"mode 2: \(A\[2\], B\[2\]\) is not stabilizable: eigenvalue 1.5"):
        u1(A=A2, B=B2)


def test_pbh_tolerance_is_scale_aware():
    """A controllable pair scaled by 1e-9 stays stabilizable; an uncontrollable one does not."""
    ctrl = AveragePredictor(A * 1e-9, B * 1e-9, A_BAR, B_BAR, K_BAR, **COMMON)
    assert ctrl.n_states == 2
    bad_A = np.array([[[1.5e-9, 0.0], [0.0, -1e-9]]] * 3)
    bad_B = np.array([[[0.0], [1e-9]]] * 3)
    with pytest.raises(ConfigurationError, match=r"mode 1: .* eigenvalue 1.5e-09"):
        AveragePredictor(bad_A, bad_B, A_BAR, B_BAR, K_BAR, **COMMON)


def test_not_hurwitz_names_mode_and_eigenvalue():
    bad = K.astype(float).copy()
    bad[2] = [[0.0, 0.0]]
    with pytest.raises(ConfigurationError,
                       match=r"mode 3: A\[3\] \+ B\[3\] K\[3\] is not Hurwitz: eigenvalue \S+ "
                             "has real part >= 0"):
        u2(K=bad)


def test_average_loop_not_hurwitz():
    with pytest.raises(ConfigurationError, match=r"A_bar \+ B_bar K_bar is not Hurwitz"):
        u1(K_bar=[[0.0, 0.0]])


@pytest.mark.parametrize("make", [
    lambda bad: StateFeedback(A, B, bad, h=0.01),
    lambda bad: SingleModePredictor(A, B, bad, mode=1, delay=1.0, h=0.01),
    lambda bad: ExactPredictor(A, B, bad, delay=1.0, h=0.01, signal=ref.Signal([0.0], [1])),
])
def test_every_gain_controller_checks_hurwitz(make):
    bad = K.astype(float).copy()
    bad[0] = [[1.0, 1.0]]
    with pytest.raises(ConfigurationError, match=r"mode 1: .* is not Hurwitz"):
        make(bad)


# -- numbers and options ----------------------------------------------------------------

@pytest.mark.parametrize("kw,pattern", [
    ({"delay": 0.0}, r"delay: 0.0 is not > 0"),
    ({"delay": -1.0}, r"delay: -1.0 is not > 0"),
    ({"delay": 1.005, "h": 0.01, "tau_d": 0.5},
     r"delay: 1.005 is not a multiple of the step h = 0.01; nearest valid values are "
     r"1 and 1.01"),
    ({"h": 0.0}, r"h: 0.0 is not > 0"),
    ({"tau_d": 0.0}, r"tau_d: 0.0 is not > 0"),
    ({"tau_d": 0.905}, r"tau_d: 0.905 is not a multiple of the step h = 0.01; nearest valid "
                       r"values are 0.9 and 0.91"),
    ({"tau_d": None}, r"tau_d: expected a number, got None"),
    ({"discretization": "euler"}, r"discretization: 'euler' is not one of 'exact', 'compat'"),
    ({"history": "mine"}, r"history: 'mine' is not one of 'own', 'published'"),
    ({"history": "published"}, r"history='published' needs true_delay="),
    ({"history": "published", "true_delay": 1.0005},
     r"true_delay: 1.0005 is not a multiple of the step h = 0.01"),
    ({"delay": float("nan")}, r"delay: nan is not finite"),
])
@pytest.mark.parametrize("make", [u1, u2])
def test_option_errors(make, kw, pattern):
    with pytest.raises(ConfigurationError, match=pattern):
        make(**kw)


def test_all_problems_reported_at_once():
    with pytest.raises(ConfigurationError) as info:
        u2(delay=-1.0, tau_d=0.905, discretization="euler")
    text = str(info.value)
    assert "delay: -1.0 is not > 0" in text and "tau_d: 0.905" in text
    assert "discretization: 'euler'" in text
    assert len(info.value.problems) == 3


def test_tau_d_may_be_omitted_without_dwell_time():
    ctrl = u2(tau_d=None, use_dwell_time=False)
    assert ctrl.describe()["tau_d"] is None


def test_single_mode_bad_mode():
    with pytest.raises(ConfigurationError, match=r"mode: 4 is not a mode number in 1..3"):
        SingleModePredictor(A, B, K, mode=4, delay=1.0, h=0.01)
    with pytest.raises(ConfigurationError, match=r"mode: 1.0 is not a mode number"):
        SingleModePredictor(A, B, K, mode=1.0, delay=1.0, h=0.01)


# -- the exact predictor's signal -------------------------------------------------------

def test_signal_without_attributes():
    with pytest.raises(ConfigurationError, match="signal: expected an object with arrays"):
        exact(signal=object())


def test_signal_modes_out_of_range():
    with pytest.raises(ConfigurationError, match=r"signal.modes: expected integers in 1..3"):
        exact(signal=ref.Signal([0.0, 1.0], [1, 4]))


def test_signal_not_increasing():
    with pytest.raises(ConfigurationError, match="strictly increasing"):
        exact(signal=ref.Signal([0.0, 1.0, 1.0], [1, 2, 3]))


def test_signal_off_grid():
    with pytest.raises(ConfigurationError, match=r"switching instant 1.005 is not on the grid"):
        exact(signal=ref.Signal([0.0, 1.005], [1, 2]))


def test_signal_starts_after_t0():
    with pytest.raises(ConfigurationError, match=r"first instant 0.5 is after t0 = 0.0"):
        exact(signal=ref.Signal([0.5], [1]))


def test_sigma_disagrees_with_signal():
    ctrl = exact()
    with pytest.raises(ConfigurationError, match=r"sigma = 2 at t = 0.0 but the signal"):
        ctrl(0.0, np.zeros(2), 2)


# -- call-time checks -----------------------------------------------------------------------

@pytest.fixture(params=["U1", "U2", "exact", "single", "state"])
def ctrl(request):
    return {
        "U1": lambda: u1(),
        "U2": lambda: u2(),
        "exact": lambda: exact(signal=ref.Signal([0.0], [1])),
        "single": lambda: SingleModePredictor(A, B, K, mode=2, delay=1.0, h=0.01),
        "state": lambda: StateFeedback(A, B, K, h=0.01),
    }[request.param]()


def test_off_grid_time(ctrl):
    with pytest.raises(ConfigurationError, match=r"t = 0.005 is not a grid point t0 \+ k h"):
        ctrl(0.005, np.zeros(2), 1)


def test_repeated_time(ctrl):
    ctrl(0.0, np.zeros(2), 1)
    with pytest.raises(ConfigurationError,
                       match=r"t = 0.0 is grid point k = 0 but the next call must be at k = 1"):
        ctrl(0.0, np.zeros(2), 1)


def test_skipped_time(ctrl):
    ctrl(0.0, np.zeros(2), 1)
    with pytest.raises(ConfigurationError,
                       match=r"t = 0.02 is grid point k = 2 but the next call must be at k = 1"):
        ctrl(0.02, np.zeros(2), 1)


def test_time_not_a_number(ctrl):
    with pytest.raises(ConfigurationError, match=r"t: expected a number"):
        ctrl("soon", np.zeros(2), 1)


@pytest.mark.parametrize("sigma,pattern", [
    (0, r"sigma = 0 at t = 0.0 is out of range; modes are 1..3"),
    (4, r"sigma = 4 at t = 0.0 is out of range; modes are 1..3"),
    (1.5, r"sigma at t = 0.0: expected an integer mode, got 1.5"),
    (True, r"sigma at t = 0.0: expected an integer mode, got True"),
])
def test_sigma_out_of_range(ctrl, sigma, pattern):
    with pytest.raises(ConfigurationError, match=pattern):
        ctrl(0.0, np.zeros(2), sigma)


def test_sigma_integral_float_is_accepted(ctrl):
    assert ctrl(0.0, np.zeros(2), 1.0).shape == (1,)


def test_x_wrong_length(ctrl):
    with pytest.raises(DimensionError, match=r"x at t = 0.0: shape \(3,\); expected \(2,\)"):
        ctrl(0.0, np.zeros(3), 1)
    with pytest.raises(DimensionError, match=r"x at t = 0.0: shape \(2, 1\); expected \(2,\)"):
        ctrl(0.0, np.zeros((2, 1)), 1)


def test_x_not_finite(ctrl):
    with pytest.raises(ConfigurationError, match=r"x at t = 0.0: entry \[2\] is nan"):
        ctrl(0.0, np.array([0.0, np.nan]), 1)


def test_failed_call_does_not_advance(ctrl):
    with pytest.raises(ConfigurationError):
        ctrl(0.0, np.array([0.0, np.nan]), 1)
    assert ctrl(0.0, np.zeros(2), 1).shape == (1,)


def test_reset_arguments(ctrl):
    with pytest.raises(DimensionError, match=r"u_history: shape \(2,\); expected \(1,\)"):
        ctrl.reset(0.0, u_history=[1.0, 2.0])
    with pytest.raises(DimensionError, match=r"x0: shape \(3,\); expected \(2,\)"):
        ctrl.reset(0.0, x0=np.zeros(3))
    with pytest.raises(ConfigurationError, match=r"t0: nan is not finite"):
        ctrl.reset(float("nan"))
    with pytest.raises(ConfigurationError, match=r"t0: expected a number, got 'zero'"):
        ctrl.reset("zero")
    with pytest.raises(ConfigurationError, match=r"u_history: .* non-finite"):
        ctrl.reset(0.0, u_history=np.inf)
    ctrl.reset(0.0, x0=[1.0, 2.0], u_history=3.0)
    np.testing.assert_allclose(ctrl.prediction, [1.0, 2.0])
