"""``swdelay sweep``, ``montecarlo`` and ``summarize``: parsing, output, files."""

import pandas as pd
import pytest

from orchestrator.cli import build_parser, main
from orchestrator.cli.batch import parse_grid, parse_overrides
from swdelay.errors import ConfigurationError

FAST = ["--set", "simulation.T=0.5", "--executor", "serial", "--no-progress"]


def test_commands_are_registered():
    parser = build_parser()
    args = parser.parse_args(["montecarlo", "paper", "-n", "3", "--out", "d"])
    assert (args.n, args.controllers, args.seed, args.executor, args.retries) == \
        (3, "U1,U2,exact", 0, "processes", 2)
    assert (args.store, args.rerun_failed, args.verify, args.append, args.connect_timeout) \
        == ("summary", None, False, False, 10.0)
    assert parser.parse_args(["montecarlo", "paper", "-n", "1", "--out", "d",
                              "--rerun-failed"]).rerun_failed == "all"
    assert parser.parse_args(["sweep", "paper", "--out", "d"]).store == "full"
    args = parser.parse_args(["sweep", "paper", "--grid", "plant.D=1:2:3", "--out", "d",
                              "--executor", "dask", "--scheduler", "tcp://h:8786"])
    assert args.grid == ["plant.D=1:2:3"] and args.scheduler == "tcp://h:8786"
    assert parser.parse_args(["summarize", "d"]).dir == "d"


def test_grid_and_overrides_are_typed_by_the_schema():
    grid = parse_grid(["plant.D=0.9:1.1:3", "controller.type=U1,U2",
                       "controller.use_dwell_time=true,false", "simulation.T=1,2"])
    assert grid == {"plant.D": [0.9, 1.0, 1.1], "controller.type": ["U1", "U2"],
                    "controller.use_dwell_time": [True, False], "simulation.T": [1.0, 2.0]}
    assert all(isinstance(v, float) for v in grid["simulation.T"])
    assert parse_overrides(["plant.D=1", "signal.tau_d=0.9"]) == {"plant.D": 1.0,
                                                                  "signal.tau_d": 0.9}
    with pytest.raises(ConfigurationError, match="unknown key 'plant.nope'"):
        parse_grid(["plant.nope=1,2"])
    with pytest.raises(ConfigurationError, match="given twice"):
        parse_grid(["plant.D=1,2", "plant.D=3"])
    with pytest.raises(ConfigurationError, match="expected KEY=VALUE"):
        parse_overrides(["plant.D"])
    with pytest.raises(ConfigurationError, match=r"^--grid plant.D: expected a number"):
        parse_grid(["plant.D=1,x"])


def test_rerun_failed_statuses():
    from orchestrator.cli.batch import _rerun_statuses

    assert _rerun_statuses(None) == ()
    assert "ok" not in _rerun_statuses("all") and "mismatch" in _rerun_statuses("all")
    assert _rerun_statuses("timeout, worker_died") == ("timeout", "worker_died")


def test_bad_input_exits_2_with_a_message(tmp_path, capsys):
    assert main(["sweep", "paper", "--grid", "plant.nope=1", "--out", str(tmp_path)]) == 2
    assert "unknown key 'plant.nope'" in capsys.readouterr().err
    assert main(["sweep", "paper", "--out", str(tmp_path)]) == 2
    assert "at least one" in capsys.readouterr().err
    assert main(["summarize", str(tmp_path / "empty")]) == 2
    assert "not a batch directory" in capsys.readouterr().err


def test_montecarlo_then_summarize(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", "paper", "-n", "2", "--controllers", "U1,U2",
                 "--no-dwell-too", "--seed", "3", "--out", str(out), *FAST]) == 0
    line = capsys.readouterr().out
    assert "8 runs in" in line and "runs/s" in line and "ok 8" in line
    assert main(["montecarlo", "paper", "-n", "2", "--controllers", "U1,U2",
                 "--no-dwell-too", "--seed", "3", "--out", str(out), *FAST]) == 0
    assert "0 runs in" in capsys.readouterr().out
    assert not (out / "runs").exists() or not any((out / "runs").iterdir())  # summary level
    assert main(["summarize", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| U1 no dwell |" in text and "| U2 | U2 no dwell | 2 |" in text
    for name in ("summary.md", "j_distributions.png", "paired_scatter.png"):
        assert (out / name).stat().st_size > 0


def test_sweep_records_every_swept_parameter(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "paper", "--grid", "plant.D=0.99:1.01:3", "--grid",
                 "controller.type=U1,U2", "--out", str(out), *FAST]) == 0
    assert "6 runs in" in capsys.readouterr().out
    table = pd.read_parquet(out / "runs.parquet")
    assert sorted(table["plant.D"].unique()) == [0.99, 1.0, 1.01]
    assert set(table["controller.type"]) == set(table["controller"]) == {"U1", "U2"}
    assert (table["status"] == "ok").all()
    for col in ("run_id", "controller", "use_dwell_time", "seed", "status", "J",
                "final_state_norm", "max_state_norm", "wall_s", "error"):
        assert col in table.columns


def _snapshot(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("argv", [
    ["montecarlo", "paper", "-n", "1", "--controllers", "U1", *FAST],
    ["summarize"],
])
def test_an_old_layout_directory_is_refused_in_one_line_and_left_unchanged(tmp_path, capsys,
                                                                           argv):
    old = tmp_path / "old"                        # the first landing's layout
    (old / "records").mkdir(parents=True)
    (old / "runs").mkdir()
    (old / "records" / "ab12.json").write_text('{"run_id": "ab12", "status": "ok"}')
    (old / "runs" / "ab12.parquet").write_bytes(b"PAR1....PAR1")
    (old / "runs.parquet").write_bytes(b"PAR1....PAR1")
    before = _snapshot(old)
    argv = [*argv, "--out", str(old)] if argv[0] != "summarize" else [*argv, str(old)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{str(old)!r} holds a batch in the old layout" in err
    assert "run the batch again with a new --out" in err
    assert _snapshot(old) == before
