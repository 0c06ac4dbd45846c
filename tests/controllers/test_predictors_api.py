"""Interface details: argument types, copies, t0 != 0, attributes, p-independent tables."""

from __future__ import annotations

import numpy as np
import pytest
import reference as ref

from controllers import (
    AveragePredictor,
    AveragingPredictor,
    Controller,
    ExactPredictor,
    SingleModePredictor,
    StateFeedback,
)
from swdelay.errors import ConfigurationError

A, B, K = ref.PAPER_A, ref.PAPER_B, ref.PAPER_K


def _all(h=0.01, D=0.1):
    sig = ref.Signal([0.0, 0.05], [1, 2])
    return [
        AveragePredictor(A, B, ref.PAPER_A_BAR, ref.PAPER_B_BAR, ref.PAPER_K_BAR, delay=D,
                         h=h, tau_d=0.03),
        AveragingPredictor(A, B, K, delay=D, h=h, tau_d=0.03),
        ExactPredictor(A, B, K, delay=D, h=h, signal=sig),
        SingleModePredictor(A, B, K, mode=2, delay=D, h=h),
        StateFeedback(A, B, K, h=h),
    ]


@pytest.mark.parametrize("ctrl", _all(), ids=lambda c: c.name)
def test_attributes(ctrl):
    assert isinstance(ctrl, Controller)
    assert (ctrl.n_states, ctrl.n_inputs, ctrl.n_modes) == (2, 1, 3)
    assert ctrl.h == 0.01
    assert ctrl.delay == (0.0 if isinstance(ctrl, StateFeedback) else pytest.approx(0.1))
    assert ctrl.prediction.shape == (2,)
    d = ctrl.describe()
    assert d["name"] == ctrl.name and d["class"] == type(ctrl).__name__
    assert ctrl.nbytes > 0


@pytest.mark.parametrize("ctrl", _all(), ids=lambda c: c.name)
def test_numpy_scalars_lists_and_copies(ctrl):
    """np.float64 t, np.int64 sigma and list x take the checked path and give the same u."""
    seq = [(0.0, [1.0, 2.0], 1), (0.01, [0.5, -1.0], 1), (0.02, [0.1, 0.3], 1)]
    plain = [ctrl(t, np.array(x), s).copy() for t, x, s in seq]
    ctrl.reset()
    odd = [ctrl(np.float64(t), x, np.int64(s)) for t, x, s in seq]
    np.testing.assert_array_equal(plain, odd)
    # the returned u and the x passed in are not aliased with internal state
    ctrl.reset()
    x = np.array([1.0, 2.0])
    u = ctrl(0.0, x, 1)
    u[:] = 1e9
    x[:] = 1e9
    ctrl.reset()
    np.testing.assert_array_equal(ctrl(0.0, np.array([1.0, 2.0]), 1), plain[0])


@pytest.mark.parametrize("ctrl", _all(), ids=lambda c: c.name)
def test_huge_but_finite_state_is_accepted(ctrl):
    u = ctrl(0.0, np.array([1e200, -1e200]), 1)
    assert u.shape == (1,)


def test_exact_predictor_with_t0_not_zero():
    """Instants are absolute times; t0 = 1 starts the grid in the middle of the signal."""
    h, D = 0.01, 0.1
    sig = ref.Signal([0.0, 1.04, 1.2], [3, 1, 2])
    shifted = ref.Signal([0.0, 0.04, 0.2], [3, 1, 2])
    a = ExactPredictor(A, B, K, delay=D, h=h, signal=sig)
    b = ExactPredictor(A, B, K, delay=D, h=h, signal=shifted)
    a.reset(1.0)
    modes = [3, 3, 3, 3, 1, 1, 1, 1, 1, 1]
    rng = np.random.default_rng(0)
    for k, s in enumerate(modes):
        x = rng.normal(size=2)
        np.testing.assert_allclose(a(1.0 + k * h, x, s), b(k * h, x, s), rtol=1e-13)


@pytest.mark.parametrize(("D", "discretization"), [(0.1, "exact"), (0.1, "compat"),
                                                     (0.5, "exact")])
def test_exact_predictor_with_signal_is_one_built_for_that_signal(D, discretization):
    """``with_signal`` shares the tables and makes its own state: its calls equal those
    of a predictor built for the new signal bit for bit, interleaved with calls of the
    one it came from, which still equal those of a predictor built for the old signal
    (D = 0.5: with the running sums of the float path; switches inside the horizon)."""
    h, steps = 0.01, 400
    rng = np.random.default_rng(4)
    first, second = (ref.signal_from_steps(ref.random_modes(rng, 3, steps + 210, 20, 90), h)
                     for _ in range(2))
    options = {"delay": D, "h": h, "discretization": discretization}
    template = ExactPredictor(A, B, K, signal=first, **options)
    moved = template.with_signal(second)
    built = [ExactPredictor(A, B, K, signal=sig, **options) for sig in (first, second)]
    assert moved._cols is template._cols and moved._floats is template._floats
    assert (template._floats[-1] is not None) == (D == 0.5)
    assert moved.describe() == built[1].describe() != template.describe()
    states = rng.normal(size=(steps, 2))
    for k in range(steps):
        for ctrl, twin, sig in ((template, built[0], first), (moved, built[1], second)):
            sigma = int(sig.modes[np.searchsorted(sig.instants, k * h + 1e-9) - 1])
            u = ctrl(k * h, states[k], sigma)
            assert u.tobytes() == twin(k * h, states[k], sigma).tobytes()
            assert ctrl.prediction.tobytes() == twin.prediction.tobytes()


def test_exact_predictor_with_signal_refuses_a_bad_signal():
    ctrl = ExactPredictor(A, B, K, delay=0.1, h=0.01, signal=ref.Signal([0.0, 0.05], [1, 2]))
    with pytest.raises(ConfigurationError, match=r"signal.modes: expected integers in 1..3"):
        ctrl.with_signal(ref.Signal([0.0, 0.05], [1, 4]))
    with pytest.raises(ConfigurationError, match=r"signal: expected an object"):
        ctrl.with_signal("not a signal")


def test_lazy_prediction_is_stable_across_reads():
    ctrl = AveragingPredictor(A, B, K, delay=0.1, h=0.01, tau_d=0.03, discretization="compat")
    rng = np.random.default_rng(2)
    for k in range(25):
        ctrl(k * 0.01, rng.normal(size=2), 1 + (k // 7) % 3)
        first = ctrl.prediction.copy()
        np.testing.assert_array_equal(ctrl.prediction, first)


def test_u2_tables_do_not_grow_with_p():
    """The step tables of U2 (gain rows, input coefficients) have the same size for p = 3, 30."""
    rng = np.random.default_rng(5)
    sizes = []
    for p in (3, 30):
        A_, B_, K_ = ref.random_system(rng, p=p, n=2, m=1, scale=0.5)
        ctrl = AveragingPredictor(A_, B_, K_, delay=1.0, h=1e-3, tau_d=0.3)
        sizes.append((ctrl._M.shape, ctrl._c.shape))
    assert sizes[0] == sizes[1]


def test_late_grid_points_computed_another_way_are_accepted():
    """At t ~ 1e6 with h = 1e-5 an ulp of t (1.2e-10) exceeds 1e-6 h: still on the grid."""
    ctrl = StateFeedback(A, B, K, h=1e-5)
    t0 = 1e6
    ctrl.reset(t0)
    for k in range(50):
        t = np.nextafter(t0 + k * 1e-5, np.inf if k % 2 else -np.inf)
        ctrl(float(t), np.ones(2), 1)
    with pytest.raises(ConfigurationError, match="not a grid point"):
        ctrl(t0 + 50 * 1e-5 + 1e-7, np.ones(2), 1)
