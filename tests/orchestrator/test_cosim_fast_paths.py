"""The lean loop's shortcuts change nothing a user sees.

- The predictors' small-problem shortcuts -- stacked tables (u_k and the prediction from
  the same two products, ``_LinearPredictor._stacked_tables``) and, on top of them, the
  step on Python floats (``_float_tables``) -- against the NumPy path they replace
  (separate products in ``step`` and ``predict``, still the path of large problems): the
  paper example in the closed loop, x, u and P to 1e-12 relative.
- The traced loop (``fmi_call_logger``: fmpy's wrappers, every call logged) against the
  untraced one (the FMU's functions on addresses): identical results.
- Port groups the recording cannot hold are refused up front.
"""

import inspect

import numpy as np
import pytest

from orchestrator.cosim import CoSimulation, PortMap
from swdelay.errors import ConfigurationError

H = 1e-3
RTOL = 1e-12


def _relative_error(a, b):
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


@pytest.mark.parametrize("law", ["U1", "U2"])
@pytest.mark.parametrize("overrides", [{}, {"controller.use_dwell_time": False},
                                       {"controller.discretization": "compat"}])
@pytest.mark.parametrize("shortcut", ["floats", "stacked"])
def test_small_step_shortcuts_agree_with_the_numpy_path(paper, paper_sim, law, overrides,
                                                        shortcut):
    scenario = paper.with_overrides(overrides) if overrides else paper
    signal = scenario.signal()
    fast = scenario.controller(law)
    reference = scenario.controller(law)
    # the shortcuts are what is being tested: on by default at the paper's sizes, and
    # U1's running window sum in the exact discretisation (a refresh every 63 steps)
    assert fast._stacked is not None and fast._floats is not None
    running = law == "U1" and "controller.discretization" not in overrides
    assert (fast._floats[-1] is not None) == running
    if shortcut == "stacked":
        fast._floats = None                     # stacked tables, NumPy products
    reference._stacked = reference._floats = None   # separate products in step/predict
    runs = [paper_sim.run(c, signal, H, 8.0, start_values=scenario.start_values())
            for c in (fast, reference)]
    assert [r.status for r in runs] == ["ok", "ok"]
    for columns in (["x[1]", "x[2]"], ["u[1]"], ["P[1]", "P[2]"]):
        a, b = (r.df[columns].to_numpy() for r in runs)
        assert _relative_error(a, b) <= RTOL, columns


@pytest.mark.parametrize("overrides", [{}, {"controller.discretization": "compat"}])
def test_exact_float_step_agrees_with_the_numpy_path(paper, paper_sim, overrides):
    """The exact predictor's float step, its one-segment shortcut included (most steps of
    the paper signal: no switch within D_c), against the NumPy walk."""
    scenario = paper.with_overrides(overrides) if overrides else paper
    fast, reference = scenario.controller("exact"), scenario.controller("exact")
    assert fast._floats is not None
    reference._floats = None
    runs = [paper_sim.run(c, scenario.signal(), H, 10.0, start_values=scenario.start_values())
            for c in (fast, reference)]
    assert [r.status for r in runs] == ["ok", "ok"]
    for columns in (["x[1]", "x[2]"], ["u[1]"], ["P[1]", "P[2]"]):
        a, b = (r.df[columns].to_numpy() for r in runs)
        assert _relative_error(a, b) <= RTOL, columns


def test_the_float_step_gets_x_as_a_list_and_a_subclass_step_an_array(paper, paper_sim):
    """The loop passes x(t_k) to the predictors' float step as a list read from its
    recording (``Controller.loop_takes_floats``); a subclass with its own ``step`` (or
    ``predict``, or ``loop_prediction``) gets the array of the protocol, and the numbers
    are the same."""
    from controllers import AveragePredictor

    seen = []

    class Logged(AveragePredictor):
        def step(self, k, x, sigma):
            seen.append(type(x))
            return super().step(k, x, sigma)

    plain = paper.controller("U1")
    described = plain.describe()
    accepted = inspect.signature(AveragePredictor.__init__).parameters

    class Predicting(AveragePredictor):
        def predict(self):                  # may read self._x: then x stays an array
            return super().predict()

    class Recording(AveragePredictor):
        def loop_prediction(self):          # its list is stored as any other value
            return list(super().loop_prediction())

    def same_law(cls):
        return cls(**{key: value for key, value in described.items() if key in accepted})

    logged = same_law(Logged)
    assert plain.loop_takes_floats and not logged.loop_takes_floats
    assert not same_law(Predicting).loop_takes_floats
    assert not same_law(Recording).loop_takes_floats
    runs = [paper_sim.run(c, paper.signal(), H, 2.0, start_values=paper.start_values())
            for c in (plain, logged)]
    assert set(seen) == {np.ndarray} and len(seen) == 2001
    assert runs[0].df.equals(runs[1].df)


def test_traced_loop_logs_every_call_and_changes_nothing(paper, paper_fmu):
    lines = []
    controller = paper.controller()
    with CoSimulation(paper_fmu, fmi_call_logger=lines.append) as traced, \
            CoSimulation(paper_fmu) as plain:
        runs = [sim.run(controller, paper.signal(), H, 0.05, start_values=paper.start_values())
                for sim in (traced, plain)]
    assert runs[0].df.equals(runs[1].df)
    steps = 50
    for name, count in (("fmi2GetReal", steps + 2), ("fmi2SetReal", steps),
                        ("fmi2DoStep", steps)):
        assert sum(line.startswith(name + "(") for line in lines) >= count, name


def test_delayed_inputs_must_match_the_inputs(paper_fmu):
    with pytest.raises(ConfigurationError, match=r"1 given for 0 inputs"):
        CoSimulation(paper_fmu, PortMap(inputs=[], delayed_inputs=["u_delayed[1]"]))


def test_fmi3_traced_loop_changes_nothing(paper, tmp_path):
    from fmus.build import build_plant_fmu

    path = build_plant_fmu(2, 1, 3, out=tmp_path / "plant3.fmu", fmi_version=3)
    start = paper.plant_spec().start_values()
    lines = []
    with CoSimulation(path, fmi_call_logger=lines.append) as traced, \
            CoSimulation(path) as plain:
        runs = [sim.run(paper.controller(), paper.signal(), H, 0.05, start_values=start)
                for sim in (traced, plain)]
    assert [r.status for r in runs] == ["ok", "ok"]
    assert runs[0].df.equals(runs[1].df)
    for name in ("fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep"):
        assert sum(line.startswith(name + "(") for line in lines) >= 50, name
