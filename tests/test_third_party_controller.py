"""A third-party controller through the entry-point group ``swdelay.controllers``.

The controller is the worked example of ``docs/controllers.md``, extracted from the page
and plugin_installed as a distribution (a ``*.dist-info`` with ``entry_points.txt`` on
``sys.path``, or on PYTHONPATH for the subprocesses). It is run from a TOML file, the
CLI and a batch. Oracle: before the first switch enters the horizon it is the exact
predictor (18), and on a constant mode it is :class:`SingleModePredictor`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from support.plugin import DOC, example_code

from controllers import ControllerInputs, SingleModePredictor, registry
from orchestrator.scenario import Scenario, check
from orchestrator.simulate import simulate
from swdelay.errors import ConfigurationError

ROOT = Path(__file__).resolve().parents[1]
PAPER_SIGNAL = ROOT / "orchestrator" / "data" / "paper_switching_signal.csv"
#: The paper's first switch is at 1.826 s: T + D = 0.5 + 1 stays before it.
SHORT = ["simulation.T=0.5"]


def _env(site: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), str(ROOT), env.get("PYTHONPATH", "")])
    return env


def _paper_inputs():
    sc = Scenario.load("paper")
    return sc, ControllerInputs(A=sc.plant.A, B=sc.plant.B, K=sc.gains(), h=sc.simulation.h,
                                delay=sc.controller_delay)


def test_the_documented_example_is_short_and_is_the_single_mode_predictor_on_one_mode():
    code = example_code()
    assert len(code.splitlines()) < 60
    module = types.ModuleType("doc_example")
    exec(compile(code, str(DOC), "exec"), module.__dict__)
    sc, inputs = _paper_inputs()
    ctrl = module.CurrentModePredictor.from_inputs(inputs)
    oracle = SingleModePredictor(inputs.A, inputs.B, inputs.K, mode=2, delay=inputs.delay,
                                 h=inputs.h)
    rng = np.random.default_rng(5)
    for c in (ctrl, oracle):
        c.reset(0.0, u_history=[0.3])
    for k in range(40):
        x = rng.normal(size=2)
        u, u_ref = ctrl(k * inputs.h, x, 2), oracle(k * inputs.h, x, 2)
        np.testing.assert_allclose(u, u_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(ctrl.prediction, oracle.prediction, rtol=1e-10, atol=1e-12)


def test_registry_lists_and_builds_the_entry_point(plugin_installed):
    assert "mylaw" in registry.names()
    entry = registry.get("mylaw")
    assert entry.cls.__module__ == "mypkg.laws" and entry.source == "mypkg"
    assert (entry.uses_dwell_time, entry.needs_signal, entry.needs_averages) == \
        (False, False, False)
    _, inputs = _paper_inputs()
    ctrl = registry.build("mylaw", inputs)
    assert ctrl.delay == pytest.approx(1.0) and ctrl.n_states == 2


def test_unknown_names_give_one_line_with_a_suggestion(plugin_installed):
    with pytest.raises(ConfigurationError) as info:
        Scenario.load("paper", ["controller.type=mylwa"])
    (msg,) = [m for m in info.value.problems if m.startswith("controller.type")]
    assert "\n" not in msg
    assert msg.startswith("controller.type: 'mylwa' is not one of 'U1', 'U2'")
    assert msg.endswith("(did you mean 'mylaw'?)")
    # the entry point's flags are checked like the built-ins'
    assert check("paper", ["controller.type=mylaw", "controller.discretization=compat"]) == [
        "controller.discretization: 'compat' is not supported by 'mylaw' (supported: 'exact')"]


def test_without_the_distribution_the_name_is_unknown():
    assert "mylaw" not in registry.names()
    with pytest.raises(ConfigurationError, match="controller.type: 'mylaw' is not one of"):
        registry.get("mylaw")


def test_from_toml(plugin_installed, tmp_path):
    text = (ROOT / "orchestrator" / "scenarios" / "paper.toml").read_text()
    text = text.replace('type = "U1"', 'type = "mylaw"').replace(
        'file = "../data/paper_switching_signal.csv"', f'file = "{PAPER_SIGNAL.as_posix()}"')
    path = tmp_path / "mylaw.toml"
    path.write_text(text)
    result = simulate(Scenario.load(path, SHORT))
    oracle = simulate("paper", SHORT, controller="exact")
    assert result.ok and result.attrs["controller"]["class"] == "CurrentModePredictor"
    np.testing.assert_allclose(result.df["u[1]"], oracle.df["u[1]"], rtol=1e-9, atol=1e-12)
    assert abs(result.df["u[1]"]).max() > 1.0          # a real control, not zeros


def test_from_the_cli(plugin_site, tmp_path):
    out = tmp_path / "run.parquet"
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator", "simulate", "paper", "--controller", "mylaw",
         "--set", SHORT[0], "--out", str(out)],
        cwd=ROOT, env=_env(plugin_site), capture_output=True, text=True, timeout=300)
    # T = 0.5 < D: the state has not felt the control yet, so the finite-horizon verdict is
    # "unstable" and simulate's exit code says so (1); the run itself reached T.
    assert "status: ok" in proc.stdout, proc.stderr
    assert proc.returncode == (0 if "verdict: stable" in proc.stdout else 1), proc.stderr
    assert "mylaw on paper" in proc.stdout
    oracle = simulate("paper", SHORT, controller="exact")
    np.testing.assert_allclose(pd.read_parquet(out)["u[1]"], oracle.df["u[1]"],
                               rtol=1e-9, atol=1e-12)
    bad = subprocess.run(
        [sys.executable, "-m", "orchestrator", "simulate", "paper", "--controller", "mylwa"],
        cwd=ROOT, env=_env(plugin_site), capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "(did you mean 'mylaw'?)" in bad.stderr


def test_in_a_batch(plugin_site, tmp_path):
    out = tmp_path / "mc"
    # dwell times >= 1.2 s: no switch before T + D = 1.1, where mylaw is the exact predictor
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator", "montecarlo", "paper", "-n", "2",
         "--controllers", "mylaw,exact", "--set", "simulation.T=0.1", "--set",
         "signal.tau_d=1.2", "--executor", "serial", "--no-progress", "--out", str(out)],
        cwd=ROOT, env=_env(plugin_site), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    runs = pd.read_parquet(out / "runs.parquet")
    assert sorted(runs["controller"]) == ["exact", "exact", "mylaw", "mylaw"]
    assert (runs["status"] == "ok").all()
    J = runs.pivot(index="sample", columns="controller", values="J")
    np.testing.assert_allclose(J["mylaw"], J["exact"], rtol=1e-9)


def test_bad_entry_points_are_reported_not_trusted(tmp_path, monkeypatch, caplog):
    info = tmp_path / "badpkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: badpkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[swdelay.controllers]\nU1 = badpkg.laws:Impostor\nbroken = badpkg.missing:Law\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with caplog.at_level("WARNING", logger="controllers.registry"):
        assert registry.names().count("U1") == 1 and "broken" in registry.names()
    assert "'U1' is a built-in controller" in caplog.text
    assert registry.get("U1").cls.__name__ == "AveragePredictor"
    with pytest.raises(ConfigurationError) as err:
        registry.get("broken")
    (msg,) = err.value.problems
    assert msg.startswith("controller.type: 'broken' (entry point 'badpkg.missing:Law') "
                          "cannot be loaded: ModuleNotFoundError")
    assert check("paper", ["controller.type=broken"]) == [msg]
