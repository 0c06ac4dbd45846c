"""engine="compiled" (orchestrator/engine.py, fmus/loop/loop.c) against the Python loop.

Oracle: the Python loop (``engine="python"``, the reference) with the Python controller,
on the same FMU, signal and start values. x, u and J agree to 1e-12 over-the-run relative
(max |diff| / max |ref|) on the paper example and on a random n = 3, m = 2, p = 4 system,
for U1, U2 (with and without dwell knowledge) and the exact predictor; so do P and tau.
The error paths are one-line errors naming why.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks.loop import build_fmu
from benchmarks.measure import make_controller
from benchmarks.systems import Case, random_signal, random_system
from orchestrator.cosim import CoSimulation
from orchestrator.scenario import Scenario
from orchestrator.simulate import simulate
from swdelay.errors import ConfigurationError

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-12
RANDOM = Case(3, 2, 4, 200)          # D = 0.2 s, h = 1e-3


def over_run(got, ref) -> float:
    """max |got - ref| / max |ref| over the whole run."""
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    return float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))


def pair(sim, ctrl, signal, h, T, **run):
    a = sim.run(ctrl, signal, h, T, engine="python", **run)
    b = sim.run(ctrl, signal, h, T, engine="compiled", **run)
    return a, b


def check_equal(a, b):
    assert a.status == b.status == "ok", (a.message, b.message)
    assert len(a.df) == len(b.df)
    assert a.attrs["engine"] == "python" and b.attrs["engine"] == "compiled"
    errors = {"x": over_run(b.x, a.x), "u": over_run(b.u, a.u),
              "J": abs(b.cost() - a.cost()) / a.cost(),
              "P": over_run(b.df.filter(like="P[").to_numpy(), a.df.filter(like="P[").to_numpy()),
              "u_delayed": over_run(b.df.filter(like="u_delayed[").to_numpy(),
                                    a.df.filter(like="u_delayed[").to_numpy())}
    assert np.array_equal(a.df["sigma"], b.df["sigma"])
    assert np.allclose(a.df["tau"], b.df["tau"], rtol=0, atol=1e-12)
    assert max(errors.values()) < TOL, errors


@pytest.fixture(scope="module")
def paper():
    scenario = Scenario.load("paper")
    spec = scenario.plant_spec()
    from fmus import plant_fmu

    sim = CoSimulation(plant_fmu(spec))
    yield scenario, spec, sim
    sim.close()


@pytest.mark.parametrize("kind,dwell", [("U1", True), ("U1", False), ("U2", True),
                                        ("U2", False), ("exact", True)])
def test_paper_example_equals_python_loop(paper, kind, dwell):
    scenario, spec, sim = paper
    scenario = scenario.with_overrides([("controller.type", kind),
                                        ("controller.use_dwell_time", dwell)])
    signal = scenario.signal()
    ctrl = scenario.controller(signal=signal)
    a, b = pair(sim, ctrl, signal, scenario.simulation.h, scenario.simulation.T,
                start_values=dict(spec.start_values()),
                u_history=list(scenario.plant.u_history))
    check_equal(a, b)


@pytest.fixture(scope="module")
def random_case():
    system = random_system(RANDOM)
    sim = CoSimulation(build_fmu(RANDOM, system))
    yield system, sim
    sim.close()


@pytest.mark.parametrize("kind", ["U1", "U2", "exact"])
def test_random_n3_m2_p4_equals_python_loop(random_case, kind):
    system, sim = random_case
    T = 3.0
    signal = random_signal(RANDOM, T + RANDOM.delay + 0.01)
    ctrl = make_controller(kind, RANDOM, system, signal)
    a, b = pair(sim, ctrl, signal, RANDOM.h, T, u_history=[0.3, -0.2])
    check_equal(a, b)


def test_without_prediction_recording_x_u_unchanged(paper):
    scenario, spec, sim = paper
    signal = scenario.signal()
    ctrl = scenario.controller(signal=signal)
    kw = dict(start_values=dict(spec.start_values()), u_history=list(scenario.plant.u_history))
    full = sim.run(ctrl, signal, 1e-3, 2.0, engine="compiled", **kw)
    for engine in ("python", "compiled"):
        lean = sim.run(ctrl, signal, 1e-3, 2.0, engine=engine, record_prediction=False, **kw)
        assert np.isnan(lean.df.filter(like="P[").to_numpy()).all()
        assert over_run(lean.x, full.x) < TOL and over_run(lean.u, full.u) < TOL


def test_divergence_stops_both_engines_at_the_same_row(paper):
    """The FMU's divergence guard (max_state_norm) ends both runs alike."""
    scenario, spec, sim = paper
    signal = scenario.signal()
    ctrl = scenario.controller(signal=signal)
    kw = dict(start_values={**dict(spec.start_values()), "max_state_norm": 2.0},
              u_history=list(scenario.plant.u_history))
    a, b = pair(sim, ctrl, signal, 1e-3, 2.0, **kw)
    assert a.status == b.status == "diverged"
    assert len(a.df) == len(b.df) and "max_state_norm" in b.message
    assert over_run(b.x, a.x) < TOL


class _ThirdParty:
    """A minimal Python controller of the protocol with no C twin."""

    n_states, n_inputs, h = 2, 1, 1e-3
    tau, prediction = 0.0, np.zeros(2)

    def reset(self, t0, x0=None, u_history=None):
        pass

    def __call__(self, t, x, sigma):
        return np.zeros(1)


def test_third_party_controller_is_refused_with_one_line(paper):
    scenario, spec, sim = paper
    with pytest.raises(ConfigurationError, match=r"_ThirdParty has no compiled twin.*run it "
                                                 r"with the python engine \(--engine python, "
                                                 r"engine='python'\)"):
        sim.run(_ThirdParty(), scenario.signal(), 1e-3, 0.1, engine="compiled",
                start_values=dict(spec.start_values()))
    # the Python loop runs it
    assert sim.run(_ThirdParty(), scenario.signal(), 1e-3, 0.1, engine="python",
                   start_values=dict(spec.start_values())).status == "ok"


def test_subclass_of_a_swdelay_controller_is_refused(paper):
    scenario, spec, sim = paper
    ctrl = scenario.controller(signal=scenario.signal())
    Sub = type("Tweaked", (type(ctrl),), {"__module__": "mypkg.laws"})
    ctrl.__class__ = Sub
    with pytest.raises(ConfigurationError, match="mypkg.laws.Tweaked has no compiled twin"):
        sim.run(ctrl, scenario.signal(), 1e-3, 0.1, engine="compiled",
                start_values=dict(spec.start_values()))


def test_unknown_engine_is_refused(paper):
    scenario, spec, sim = paper
    ctrl = scenario.controller(signal=scenario.signal())
    with pytest.raises(ConfigurationError, match="engine: 'fast' is not one of python, "
                                                 "compiled"):
        sim.run(ctrl, scenario.signal(), 1e-3, 0.1, engine="fast")
    with pytest.raises(ConfigurationError, match="engine: 'fast'"):
        simulate("paper", engine="fast", simulation__T=0.1)


def test_fmi_call_logger_is_refused(paper):
    scenario, spec, _ = paper
    from fmus import plant_fmu

    with CoSimulation(plant_fmu(spec), fmi_call_logger=lambda *a: None) as sim:
        with pytest.raises(ConfigurationError, match="cannot trace FMI calls"):
            sim.run(scenario.controller(signal=scenario.signal()), scenario.signal(), 1e-3,
                    0.1, engine="compiled")


def test_simulate_api_compiled_equals_python():
    a = simulate("paper", simulation__T=2.0)
    b = simulate("paper", simulation__T=2.0, engine="compiled")
    check_equal(a, b)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "orchestrator", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_cli_engine_option():
    py = run_cli("simulate", "paper", "--set", "simulation.T=2", "-q")
    cc = run_cli("simulate", "paper", "--set", "simulation.T=2", "-q", "--engine", "compiled")
    assert py.returncode == cc.returncode == 0, cc.stderr
    j = [line for line in py.stdout.splitlines() if line.startswith("J =")]
    assert j and j == [line for line in cc.stdout.splitlines() if line.startswith("J =")]
    bad = run_cli("simulate", "paper", "--engine", "turbo")
    assert bad.returncode == 2 and "invalid choice: 'turbo'" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_timeout_is_reported_by_the_compiled_engine(paper):
    """The C loop checks the clock after the first step and then every 1024 steps (the
    Python loop at every step): a limit already past then stops it where the Python loop
    stops, keeping the rows it made up to the grid point whose doStep was the last."""
    scenario, spec, sim = paper
    signal = scenario.signal()
    ctrl = scenario.controller(signal=signal)
    result = sim.run(ctrl, signal, 1e-3, 10.0, engine="compiled", timeout=1e-9,
                     start_values=dict(spec.start_values()))
    assert result.status == "timeout"
    assert "wall-clock limit 1e-09 s reached at t = 0.001" in result.message
    assert len(result.df) == 1 and np.isfinite(result.x).all()      # as the Python loop
