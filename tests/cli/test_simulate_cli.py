"""``swdelay simulate`` and ``swdelay scenario check|list``."""

import pytest

from orchestrator.cli import main
from orchestrator.results import SimulationResult

BROKEN = """
[plant]
D = 1.0
x0 = [1.0]
[[plant.modes]]
A = [[1.0, 0.0], [0.0, 1.0]]
B = [[0.0], [1.0]]
[design]
poles = [-1.0, -2.0]
[controller]
type = "U9"
[signal]
instants = [0.0, 0.3]
modes = [1, 1]
tau_d = 0.5
[simulation]
h = 0.001
T = 2.0
integrater = "exact"
"""


def test_simulate_paper_prints_j_status_and_summary_and_writes_parquet(tmp_path, capsys):
    out = tmp_path / "run.parquet"
    code = main(["simulate", "paper", "--set", "simulation.T=2", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    lines = text.splitlines()
    assert lines[0].startswith("J = ") and "(exact)" in lines[0]
    assert lines[1] == "status: ok"
    assert lines[2].startswith("U1 on paper: 2001 rows, h = 0.001, T = 2, D = 1")
    res = SimulationResult.read_parquet(out)
    assert res.status == "ok" and len(res.df) == 2001
    j_printed = float(lines[0].split()[2])
    assert j_printed == pytest.approx(res.cost(), rel=1e-5)
    assert res.attrs["scenario"]["simulation"]["T"] == 2


def test_controller_and_no_dwell_flags_reach_the_scenario(tmp_path, capsys):
    out = tmp_path / "run.csv"
    code = main(["simulate", "paper", "--controller", "U2", "--no-dwell", "--set",
                 "simulation.T=0.5", "--out", str(out)])
    assert code == 0
    assert "U2 (no dwell) on paper" in capsys.readouterr().out
    assert out.read_text().startswith('"time","x[1]"')


def test_a_failed_run_exits_non_zero_and_says_why(capsys):
    code = main(["simulate", "paper", "--controller", "state-feedback", "--set",
                 "plant.max_state_norm=3", "--set", "simulation.T=10"])
    text = capsys.readouterr().out
    assert code == 1
    assert "status: diverged" in text and "J = nan" in text


@pytest.mark.parametrize("item, message", [
    ("controller.use_dwel=false", "did you mean 'controller.use_dwell_time'"),
    ("simulation.h=fast", "simulation.h: expected a number, got 'fast'"),
    ("controller.use_dwell_time=3", "expected true or false, got '3'"),
])
def test_bad_set_is_a_configuration_error(item, message, capsys):
    assert main(["simulate", "paper", "--set", item]) == 2
    assert message in capsys.readouterr().err


def test_scenario_check_lists_every_problem(tmp_path, capsys):
    path = tmp_path / "broken.toml"
    path.write_text(BROKEN)
    assert main(["scenario", "check", str(path)]) == 1
    text = capsys.readouterr().out
    assert "problem(s)" in text
    for want in ("simulation.integrater: unknown key (did you mean 'simulation.integrator'?)",
                 "plant.x0: 1 entries, expected 2",
                 "controller.type: 'U9' is not one of",
                 "signal: interval 1 [0, 0.3) lasts 0.3 < tau_d = 0.5"):
        assert want in text, want


def test_scenario_check_ok_and_list(capsys):
    assert main(["scenario", "check", "paper"]) == 0
    assert capsys.readouterr().out.strip() == "paper: ok"
    assert main(["scenario", "list"]) == 0
    assert "paper" in capsys.readouterr().out.split()


def test_unknown_scenario_name(capsys):
    assert main(["simulate", "no-such-scenario"]) == 2
    assert "no shipped scenario" in capsys.readouterr().err
