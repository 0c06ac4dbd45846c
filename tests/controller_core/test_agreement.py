"""The C core equals the Python controllers step by step (u, tau and the prediction P).

Both controllers get the same long sequence of states (random, so that every coefficient
matters) and modes, from a nonzero input history; their outputs must agree to
``TOL = 1e-12`` norm-wise relative over the run (|u_C - u_py| <= TOL max |u_py| at
every step), tau exactly, when the Python controller builds its tables from the same
exponential as the core (the plant's expm; fixture ``plant_expm``). Against the
unmodified Python controller (scipy's expm, an ulp or two away) the bound is
``TOL_SCIPY = 5e-12``: the paper's example amplifies that ulp through
|K_bar e^{A_bar D} B_bar| = 175 to about 1e-12 (measured up to 1.04e-12 in P).
Cases: U1, U2 with and without dwell knowledge, the exact predictor, the single-mode
predictor and state feedback; both discretisations; history "own" and "published" with
a true delay shorter and longer than D_c; the paper example (the dwell-window regime,
tau_d < D) and a random n = 3, m = 2, p = 4 system (the tau = D_c regime, tau_d > D).
"""

from __future__ import annotations

import numpy as np
import pytest
from core_support import twin
from support.systems import TOL, normwise

import controllers.exact
from controllers import _tables, predictors
from fmus.controller import zoh

TOL_SCIPY = 5e-12
ORACLES = {"plant-expm": TOL, "scipy-expm": TOL_SCIPY}

LAWS = [("U1", True), ("U1", False), ("U2", True), ("U2", False), ("exact", True)]
HISTORIES = [("own", 1.0), ("published", 0.95), ("published", 1.05)]


def drive(py, c, system, steps, sigmas, seed=3):
    """Step both controllers with the same random states; return their records."""
    rng = np.random.default_rng(seed)
    n = system.A.shape[1]
    py.reset(0.0, x0=system.x0, u_history=system.u_history)
    c.reset(0.0, x0=system.x0, u_history=system.u_history)
    rec = {key: ([], []) for key in ("u", "P", "tau")}
    assert np.array_equal(c.prediction, py.prediction)
    for k in range(steps):
        x = rng.normal(size=n)
        t = k * system.h
        s = int(sigmas[k])
        for i, ctrl in enumerate((py, c)):
            rec["u"][i].append(ctrl(t, x, s))
            rec["P"][i].append(ctrl.prediction)
            rec["tau"][i].append(ctrl.tau)
    return {key: (np.array(a), np.array(b)) for key, (a, b) in rec.items()}


def fast_modes(rng, p, steps, longest=400):
    """Modes that switch faster than tau_d now and then (segments of 1 .. longest steps)."""
    out, mode = [], 1
    while len(out) < steps:
        out += [mode] * int(rng.integers(1, longest))
        mode = int(rng.choice([q for q in range(1, p + 1) if q != mode]))
    return np.array(out[:steps])


@pytest.fixture(params=sorted(ORACLES))
def tol(request, monkeypatch):
    """The oracle's exponential and the tolerance that goes with it."""
    if request.param == "plant-expm":
        monkeypatch.setattr(predictors, "zoh", zoh)
        monkeypatch.setattr(controllers.exact, "zoh", zoh)
    return ORACLES[request.param]


@pytest.fixture(params=["default", "direct", "running"])
def sums(request, monkeypatch):
    """The ways of summing a window: one product, or the running (Horner) form.

    ``default``: each library's own choice (at these sizes Python sums directly, the core
    mostly in running form); ``direct``: both direct; ``running``: both running
    (SlidingSum.direct_size = 0 and direct_max = -1), as Python does at large D/h.
    """
    if request.param == "default":
        return {}
    if request.param == "direct":
        return {"direct_max": 10**12}
    monkeypatch.setattr(_tables.SlidingSum, "direct_size", 0)
    return {"direct_max": -1}


@pytest.mark.parametrize("discretization", ["exact", "compat"])
@pytest.mark.parametrize("history,delay_factor", HISTORIES)
@pytest.mark.parametrize("kind,dwell", LAWS)
def test_core_equals_python_step_by_step(system, tol, sums, kind, dwell, discretization,
                                         history, delay_factor):
    N = round(system.D / system.h)
    delay = round(N * delay_factor) * system.h
    py = system.python(kind, use_dwell_time=dwell, discretization=discretization,
                       history=history, delay=delay)
    c = twin(py, **sums)
    assert (c.n_states, c.n_inputs, c.n_modes, c.h) == (py.n_states, py.n_inputs,
                                                        py.n_modes, py.h)
    assert c.delay == pytest.approx(py.delay, rel=1e-15)
    steps = 3 * N + 7
    p = system.A.shape[0]
    if kind == "exact":
        sigmas = system.signal.modes_on_grid(system.h, steps)
    else:
        sigmas = fast_modes(np.random.default_rng(11), p, steps)
    rec = drive(py, c, system, steps, sigmas)
    u_py, u_c = rec["u"]
    assert np.abs(u_py).max() > 1e-3          # a run with something to compare
    assert normwise(u_c, u_py) < tol
    assert normwise(rec["P"][1], rec["P"][0]) < tol
    assert np.array_equal(rec["tau"][1], rec["tau"][0])
    if dwell and kind != "exact":
        assert rec["tau"][0].max() > 0        # the dwell logic was exercised


@pytest.mark.parametrize("discretization", ["exact", "compat"])
def test_single_mode_and_state_feedback(system, discretization, plant_expm):
    N = round(system.D / system.h)
    for kind in ("single-mode", "state-feedback"):
        py = system.python(kind, discretization=discretization)
        c = twin(py)
        sigmas = fast_modes(np.random.default_rng(5), system.A.shape[0], 2 * N)
        rec = drive(py, c, system, 2 * N, sigmas)
        assert normwise(rec["u"][1], rec["u"][0]) < TOL, kind
        assert normwise(rec["P"][1], rec["P"][0]) < TOL, kind
        assert not np.any(rec["tau"][1])


def test_reset_restarts_identically(system):
    """A second run after reset (another t0 and history) equals a fresh controller."""
    py = system.python("U2")
    c, fresh = twin(py), twin(py)
    N = round(system.D / system.h)
    sigmas = fast_modes(np.random.default_rng(2), system.A.shape[0], N + 50)
    drive(py, c, system, N + 50, sigmas)
    t0 = 3 * system.h
    rng = np.random.default_rng(9)
    c.reset(t0, x0=system.x0, u_history=-system.u_history)
    fresh.reset(t0, x0=system.x0, u_history=-system.u_history)
    for k in range(N + 20):
        x = rng.normal(size=system.A.shape[1])
        a = c(t0 + k * system.h, x, int(sigmas[k]))
        b = fresh(t0 + k * system.h, x, int(sigmas[k]))
        assert np.array_equal(a, b)
        assert np.array_equal(c.prediction, fresh.prediction)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["U1", "U2", "exact"])
def test_long_horizon_default_settings(kind, plant_expm):
    """D/h = 10000 (the paper with h = 1e-4): both libraries' default sums, 2.5 D long."""
    from support.systems import paper_system

    system = paper_system()
    system.h = 1e-4
    py = system.python(kind)
    c = twin(py)
    steps = 25_000
    if kind == "exact":
        sigmas = system.signal.modes_on_grid(system.h, steps)
    else:
        sigmas = fast_modes(np.random.default_rng(4), 3, steps)
    rec = drive(py, c, system, steps, sigmas)
    assert normwise(rec["u"][1], rec["u"][0]) < TOL
    assert normwise(rec["P"][1], rec["P"][0]) < TOL
    assert np.array_equal(rec["tau"][1], rec["tau"][0])


@pytest.mark.parametrize("discretization", ["exact", "compat"])
@pytest.mark.parametrize("history,delay_factor", HISTORIES)
def test_exact_predictor_with_many_switches_in_the_horizon(system, sums, discretization,
                                                          history, delay_factor, plant_expm):
    """Segments of 1 .. N/3 steps: interior segments (cached once final) at every step."""
    from orchestrator import SwitchingSignal

    N = round(system.D / system.h)
    delay = round(N * delay_factor) * system.h
    steps = 3 * N + 7
    p = system.A.shape[0]
    modes = fast_modes(np.random.default_rng(21), p, steps + 2 * N, longest=max(2, N // 3))
    cuts = np.flatnonzero(np.diff(modes)) + 1
    signal = SwitchingSignal(np.concatenate([[0], cuts]) * system.h,
                             np.concatenate([[modes[0]], modes[cuts]]))
    system = type(system)(**{**system.__dict__, "signal": signal})
    py = system.python("exact", discretization=discretization, history=history, delay=delay)
    c = twin(py, **sums)
    rec = drive(py, c, system, steps, signal.modes_on_grid(system.h, steps))
    assert normwise(rec["u"][1], rec["u"][0]) < TOL
    assert normwise(rec["P"][1], rec["P"][0]) < TOL
