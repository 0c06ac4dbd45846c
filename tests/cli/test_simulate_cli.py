"""``swdelay simulate`` and ``swdelay scenario check|list|show``."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
from support.fakes import LONG_SCENARIO

from orchestrator.cli import main
from orchestrator.results import SimulationResult, is_stable
from orchestrator.scenario import Scenario, read_toml

ROOT = Path(__file__).resolve().parents[2]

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


def _cli(*args, cwd=ROOT, **kw):
    """``python3 -m orchestrator ARGS`` in a subprocess (what a user's shell sees)."""
    return subprocess.run([sys.executable, "-m", "orchestrator", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600, **kw)


def _one_line_error(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for needle in needles:
        assert needle in lines[0]


def test_simulate_paper_prints_j_status_verdict_and_summary_and_writes_parquet(tmp_path,
                                                                                 capsys):
    out = tmp_path / "run.parquet"
    code = main(["simulate", "paper", "--out", str(out)])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("J = ") and "(exact)" in lines[0]
    assert lines[1] == "status: ok"
    assert lines[2].startswith("verdict: stable (decay ratio ")
    assert "< 0.5); |x(T)| = " in lines[2] and "max |x| = " in lines[2]
    assert lines[3].startswith("U1 on paper: 10001 rows, h = 0.001, T = 10, D = 1")
    assert code == 0
    res = SimulationResult.read_parquet(out)
    assert res.status == "ok" and len(res.df) == 10001
    assert float(lines[0].split()[2]) == pytest.approx(res.cost(), rel=1e-5)
    assert is_stable(res.time, res.x, 10.0)          # the verdict printed is is_stable's
    assert res.attrs["scenario"]["simulation"]["T"] == 10


def test_controller_and_no_dwell_flags_reach_the_scenario(tmp_path, capsys):
    out = tmp_path / "run.csv"
    main(["simulate", "paper", "--controller", "U2", "--no-dwell", "--set",
          "simulation.T=0.5", "--out", str(out)])
    assert "U2 (no dwell) on paper" in capsys.readouterr().out
    assert out.read_text().startswith('"time","x[1]"')


def test_state_feedback_blows_up_and_is_reported_unstable_with_rc_1(capsys):
    # "What was seen" 1: status ok, exit 0 for |x(T)| = 2.45e9.
    code = main(["simulate", "paper", "--controller", "state-feedback"])
    lines = capsys.readouterr().out.splitlines()
    assert code == 1
    assert lines[1] == "status: ok"                  # it did reach T ...
    assert lines[2].startswith("verdict: unstable (decay ratio ")   # ... but blew up
    x_T = float(lines[2].split("|x(T)| = ")[1].split(",")[0])
    assert x_T > 1e6


def test_a_horizon_of_one_step_runs_and_says_there_is_no_verdict(tmp_path, capsys):
    out = tmp_path / "one.parquet"
    code = main(["simulate", "paper", "--set", "simulation.T=0.001", "--out", str(out)])
    lines = capsys.readouterr().out.splitlines()
    assert code == 1 and lines[1] == "status: ok"
    assert lines[2].startswith("verdict: none (T = 0.001 is too short for a decay ratio")
    assert len(SimulationResult.read_parquet(out).df) == 2


def test_a_failed_run_exits_non_zero_and_says_why(capsys):
    code = main(["simulate", "paper", "--controller", "state-feedback", "--set",
                 "plant.max_state_norm=3", "--set", "simulation.T=10"])
    text = capsys.readouterr().out
    assert code == 1
    assert "status: diverged" in text and "J = nan" in text
    assert "verdict: unstable (the run did not reach T)" in text


# ------------------------------------------------------------------ environment errors


@pytest.mark.parametrize(("target", "needle"), [
    ("missing/run.parquet", "does not exist"),
    ("/proc/run.parquet", "is not writable"),
    (".", "is a directory"),
    ("run.txt", "extension '.txt' does not name a format; use .parquet or .csv"),
])
def test_bad_out_paths_fail_before_the_run_in_one_line(tmp_path, target, needle):
    path = target if target.startswith("/") else str(tmp_path / target)
    proc = _cli("simulate", "paper", "--out", path)
    _one_line_error(proc, "--out", needle)
    assert proc.stdout == ""                         # nothing ran, nothing was printed
    assert not (tmp_path / "run.txt").exists()


def test_read_only_folder_is_refused(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders; /proc covers the refusal")
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        _one_line_error(_cli("simulate", "paper", "--out", str(folder / "r.parquet")),
                        "is not writable")
    finally:
        folder.chmod(0o700)


def test_out_never_replaces_an_existing_file_without_force(tmp_path):
    out = tmp_path / "run.parquet"
    out.write_bytes(b"my precious data")
    proc = _cli("simulate", "paper", "--set", "simulation.T=1", "--out", str(out))
    _one_line_error(proc, "exists; pass --force to replace it")
    assert out.read_bytes() == b"my precious data"
    proc = _cli("simulate", "paper", "--set", "simulation.T=1", "--out", str(out), "--force")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr   # T = 1 < D: unstable
    assert len(pd.read_parquet(out)) == 1001


def test_plot_path_is_checked_too(tmp_path):
    _one_line_error(_cli("simulate", "paper", "--plot", str(tmp_path / "fig.txt")),
                    "--plot", "use .png or .svg or .pdf")


def test_a_huge_horizon_is_refused_with_a_size_estimate(tmp_path):
    path = tmp_path / "long.toml"
    path.write_text(LONG_SCENARIO.format(T="1e9"))
    proc = _cli("simulate", str(path))
    _one_line_error(proc, "records 1,000,000,000,001 rows", "GiB", "shorten T or enlarge h")


def test_ctrl_c_during_simulate_exits_130_with_one_line(tmp_path):
    path = tmp_path / "long.toml"
    path.write_text(LONG_SCENARIO.format(T="2000"))
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "-v", "simulate",
                             str(path), "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            # the child gets Python's Ctrl-C handler even if something in
                            # this test process left SIGINT ignored (it would inherit that)
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    for line in proc.stderr:                  # -v logs when the loop starts
        if "simulating long: 2000000 steps" in line:
            break
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "swdelay simulate: interrupted"
    assert "Traceback" not in err and "J = " not in out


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


def test_scenario_check_ok_and_list_with_descriptions(capsys):
    assert main(["scenario", "check", "paper"]) == 0
    assert capsys.readouterr().out.strip() == "paper: ok"
    assert main(["scenario", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = {line.split()[0]: line.split(None, 1)[1] for line in lines}
    assert rows["paper"] == Scenario.load("paper").description
    assert rows["random-dwell"] == Scenario.load("random-dwell").description


UNDESIGNABLE = """
[plant]
D = 1.0
x0 = [1.0, -1.0]
[[plant.modes]]
A = {A}
B = [[0.0], [1.0]]
[design]
poles = {poles}
[controller]
type = "U1"
[signal]
instants = [0.0]
modes = [1]
tau_d = 0.5
[simulation]
h = 0.001
T = 2.0
"""


@pytest.mark.parametrize(("A", "poles", "needle"), [
    ("[[1.0, 0.0], [0.0, 2.0]]", "[-2.0, -3.0]", "not controllable"),
    ("[[1.0, 1.0], [0.0, 2.0]]", "[-2.0, -2.0]", "cannot place poles"),
])
def test_scenario_check_finds_what_simulate_rejects(tmp_path, capsys, A, poles, needle):
    path = tmp_path / "bad.toml"
    path.write_text(UNDESIGNABLE.format(A=A, poles=poles))
    assert main(["simulate", str(path)]) == 2
    simulate_err = capsys.readouterr().err
    assert needle in simulate_err
    assert main(["scenario", "check", str(path)]) == 1
    text = capsys.readouterr().out
    assert "1 problem(s)" in text and needle in text


def test_scenario_show_writes_a_standalone_copy_that_loads_anywhere(tmp_path):
    proc = _cli("scenario", "show", "paper")
    assert proc.returncode == 0 and proc.stderr == ""
    copy = tmp_path / "elsewhere" / "my.toml"
    copy.parent.mkdir()
    copy.write_text(proc.stdout)
    raw = read_toml(copy)
    assert "file" not in raw["signal"]
    mine, shipped = Scenario.load(copy), Scenario.load("paper")
    assert mine.signal() == shipped.signal()
    assert mine.plant == shipped.plant and mine.design == shipped.design
    env = {**os.environ, "PYTHONPATH": str(ROOT)}      # this worktree, run elsewhere
    run = _cli("simulate", str(copy), cwd=tmp_path, env=env)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[0] == _cli("simulate", "paper").stdout.splitlines()[0]


def test_scenario_show_of_an_unknown_name_is_one_error(capsys):
    assert main(["scenario", "show", "nope"]) == 2
    assert "no shipped scenario" in capsys.readouterr().err


def test_unknown_scenario_name(capsys):
    assert main(["simulate", "no-such-scenario"]) == 2
    assert "no shipped scenario" in capsys.readouterr().err


@pytest.mark.slow
def test_progress_bar_on_a_terminal_for_a_long_run_and_never_in_a_pipe(tmp_path):
    import fcntl
    import pty
    import struct
    import termios

    path = tmp_path / "long.toml"
    path.write_text(LONG_SCENARIO.format(T="400"))
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))  # 120 cols
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "simulate", str(path)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    chunks = []

    def drain():                               # read the terminal while the run goes on
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain)
    reader.start()
    out, _ = proc.communicate(timeout=600)
    reader.join(timeout=60)
    os.close(master)
    terminal = b"".join(chunks).decode(errors="replace")
    assert proc.returncode == 0, terminal
    assert "long:" in terminal and "step/s" in terminal          # tqdm drew on the TTY
    assert "step/s" not in out
    quiet = _cli("simulate", str(path), "--quiet")
    assert quiet.returncode == 0 and quiet.stderr == ""
