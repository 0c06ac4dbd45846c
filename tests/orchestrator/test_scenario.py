"""Scenario files: loading, whole-file validation, overrides, builders."""

import textwrap

import numpy as np
import pytest

from orchestrator.scenario import Scenario, apply_overrides, check, parse_override, shipped_names
from orchestrator.signals import SwitchingSignal
from swdelay.errors import ConfigurationError, DimensionError

MINIMAL = """
[plant]
D = 0.5
x0 = [1.0, 0.0]
[[plant.modes]]
A = [[0.0, 1.0], [1.0, 0.0]]
B = [[0.0], [1.0]]
[[plant.modes]]
A = [[0.0, 1.0], [2.0, 0.0]]
B = [[0.0], [2.0]]
[design]
poles = [-1.0, -2.0]
[signal]
instants = [0.0, 1.0]
modes = [1, 2]
tau_d = 0.5
tau_bar_d = 5.0
[simulation]
h = 0.01
T = 2.0
"""


def test_paper_scenario_is_section_4():
    s = Scenario.load("paper")
    assert "paper" in shipped_names()
    assert s.plant.dims == (2, 1, 3)
    assert s.plant.D == 1.0 and s.plant.x0 == (1.0, -1.0) and s.plant.u_history == (0.0,)
    np.testing.assert_allclose(s.plant.A[1], [[0.97, 1.15], [1.06, 2.09]])
    np.testing.assert_allclose(s.plant.B[:, 1, 0], [1.0, 1.05, 1.1])
    assert (s.simulation.h, s.simulation.T, s.simulation.integrator) == (1e-3, 10.0, "exact")
    assert (s.signal_config.tau_d, s.signal_config.tau_bar_d) == (0.9, 3.0)
    assert s.signal() == SwitchingSignal.paper()
    A_bar, B_bar, K_bar = s.averages()
    np.testing.assert_allclose(A_bar, [[1.0280, 1.1077], [1.0837, 2.0562]])
    np.testing.assert_allclose(B_bar, [[0.0], [1.05]])
    np.testing.assert_allclose(K_bar, [[-11.7782, -7.7318]])
    np.testing.assert_allclose(s.gains()[:, 0, :], [[-13, -8], [-10.7742, -7.6762],
                                                    [-10.5564, -7.4636]], atol=1e-4)


def test_dict_round_trip_and_relative_signal_file(tmp_path):
    (tmp_path / "sig").mkdir()
    SwitchingSignal([0.0, 1.0], [2, 1]).to_csv(tmp_path / "sig" / "s.csv")
    text = MINIMAL.replace("instants = [0.0, 1.0]\nmodes = [1, 2]", 'file = "sig/s.csv"')
    path = tmp_path / "case.toml"
    path.write_text(text)
    s = Scenario.load(path)
    assert s.name == "case"
    assert s.signal().modes.tolist() == [2, 1]
    again = Scenario.from_dict(s.to_dict(), base_dir=s.base_dir)
    assert again == s


def test_a_scenario_with_several_mistakes_reports_all_of_them():
    text = textwrap.dedent("""
        [plant]
        D = -1
        x0 = [1, 2, 3]
        [[plant.modes]]
        A = [[1, 0], [0, 1]]
        B = [[0], [1]]
        [[plant.modes]]
        A = [[1, 0], [0, 1]]
        B = [[0], [1], [2]]
        [design]
        poles = [-1, -2]
        K = [[[1, 2]], [[1, 2]]]
        nrm = 2
        [controller]
        type = "U3"
        use_dwell_time = "yes"
        [signal]
        instants = [0, 0.5, 0.7]
        modes = [1, 2, 3]
        tau_d = 0.3
        [simulation]
        h = 0.001
        T = 1.0005
        integrator = "eular"
    """)
    with pytest.raises(DimensionError) as info:
        Scenario.from_toml(text)
    msgs = info.value.problems
    expected = [
        "design.nrm: unknown key (did you mean 'design.norm'?)",
        "controller.use_dwell_time: expected true or false, got 'yes'",
        "simulation.T: 1.0005 is not a multiple of the step h = 0.001",
        "simulation.integrator: 'eular' is not one of 'exact', 'euler' (did you mean 'euler'?)",
        "plant.D: -1.0 is not > 0",
        "plant.modes[2].B: 3 rows, expected 2",
        "plant.x0: 3 entries, expected 2",
        "design: give exactly one of design.poles, design.lqr, design.K (got poles, K)",
        "controller.type: 'U3' is not one of",
        "signal: interval 3 starting at 0.7: mode 3 out of range 1..2",
        "signal: interval 2 [0.5, 0.7) lasts 0.2 < tau_d = 0.3",
    ]
    for want in expected:
        assert any(m.startswith(want) for m in msgs), (want, msgs)
    assert len(msgs) == len(expected)


def test_signal_problems_are_reported_with_the_scenario():
    text = MINIMAL.replace("instants = [0.0, 1.0]\nmodes = [1, 2]",
                           "instants = [0.0, 0.2, 1.0005]\nmodes = [1, 3, 1]")
    with pytest.raises(ConfigurationError) as info:
        Scenario.from_toml(text)
    msgs = "\n".join(info.value.problems)
    assert "signal: interval 2 starting at 0.2: mode 3 out of range 1..2" in msgs
    assert "signal: interval 1 [0, 0.2) lasts 0.2 < tau_d = 0.5" in msgs
    assert "signal: switching instant(s) 1.0005 not on the grid h = 0.01" in msgs
    snapped = text.replace("tau_bar_d = 5.0", "tau_bar_d = 5.0\nsnap = true")
    with pytest.raises(ConfigurationError) as info, pytest.warns(UserWarning, match="snapped"):
        Scenario.from_toml(snapped)
    assert not any("not on the grid" in m for m in info.value.problems)


@pytest.mark.parametrize("patch, match", [
    ('[controller]\ntype = "single-mode"', "controller.mode: required"),
    ('[controller]\ntype = "single-mode"\nmode = 3', "controller.mode: 3 is out of range 1..2"),
    ('[controller]\ndelay = 0.505', r"controller.delay \(the controller's delay D_c\): 0.505"),
    ('[controller]\ndiscretisation = "exact"', "did you mean 'controller.discretization'"),
    ("[simulation2]\nh = 1", "simulation2: unknown key"),
    ('[design.lqr]\nQ = [[1, 0], [0, -1]]\nR = [[1]]', "design: give exactly one"),
])
def test_single_mistakes(patch, match):
    with pytest.raises(ConfigurationError, match=match):
        Scenario.from_toml(MINIMAL + "\n" + patch + "\n")


def test_lqr_weights_are_checked():
    text = MINIMAL.replace("poles = [-1.0, -2.0]", "lqr = { Q = [[1, 0], [0, -1]], R = [[0]] }")
    with pytest.raises(ConfigurationError) as info:
        Scenario.from_toml(text)
    msgs = "\n".join(info.value.problems)
    assert "design.lqr.Q: not positive semidefinite" in msgs
    assert "design.lqr.R: not positive definite" in msgs


def test_overrides_are_typed_by_the_schema():
    assert parse_override("controller.use_dwell_time=false") == ("controller.use_dwell_time",
                                                                  False)
    assert parse_override("simulation.integrator=euler") == ("simulation.integrator", "euler")
    assert parse_override("simulation.h = 1e-2") == ("simulation.h", 1e-2)
    assert parse_override("plant.x0=[2, 3]") == ("plant.x0", [2, 3])
    assert parse_override("signal.random=5") == ("signal.random", 5)
    s = Scenario.load("paper", ["controller.use_dwell_time=false", "simulation.integrator=euler",
                                "plant.modes[2].A=[[1, 2], [3, 4]]"])
    assert s.controller_config.use_dwell_time is False
    assert s.simulation.integrator == "euler"
    assert s.plant.modes[1].A == ((1.0, 2.0), (3.0, 4.0))
    assert s.with_overrides({"controller.type": "U2"}).controller_config.type == "U2"


@pytest.mark.parametrize("item, match", [
    ("controller.use_dwel=false", "unknown key 'controller.use_dwel' "
                                  r"\(did you mean 'controller.use_dwell_time'\?\)"),
    ("controller.use_dwell_time=maybe", "expected true or false, got 'maybe'"),
    ("simulation.h=fast", "simulation.h: expected a number, got 'fast'"),
    ("signal.random=1.5", "signal.random: expected an integer"),
    ("plant.modes.A=[[1]]", "array of tables"),
    ("plant.modes[9].A=[[1]]", "index 9 is out of range"),
    ("plant", "expected key=value"),
    ("design.lqr=1", "is a table"),
])
def test_bad_overrides(item, match):
    with pytest.raises(ConfigurationError, match=match):
        apply_overrides(Scenario.load("paper").to_dict(), [item])


def test_override_values_are_validated_like_the_file():
    with pytest.raises(ConfigurationError, match="simulation.integrator: 'rk4' is not one of"):
        Scenario.load("paper", ["simulation.integrator=rk4"])


def test_check_returns_every_problem_and_unknown_sources(tmp_path):
    assert check("paper") == []
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\n")
    assert "TOML syntax" in check(bad)[0]
    with pytest.raises(ConfigurationError, match="no shipped scenario of that name"):
        Scenario.load("nonexistent")


def test_random_signal_from_a_seed_is_reproducible():
    text = MINIMAL.replace("instants = [0.0, 1.0]\nmodes = [1, 2]", "random = 11")
    s = Scenario.from_toml(text)
    assert s.signal() == s.signal()
    assert s.signal().on_grid(0.01)
    assert s.signal().problems(0.5, 5.0, 2, 2.0) == []


@pytest.mark.parametrize("name", shipped_names())
def test_every_shipped_scenario_is_valid_and_builds_its_controller(name):
    assert check(name) == []
    s = Scenario.load(name)
    ctrl = s.controller()
    assert (ctrl.n_states, ctrl.n_inputs, ctrl.n_modes) == s.plant.dims
