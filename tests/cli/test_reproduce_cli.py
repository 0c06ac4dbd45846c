"""`swdelay reproduce --out DIR [--fast]`: parsing, plan selection, printed summary, errors."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import orchestrator.reproduce as R
from orchestrator.cli import build_parser, main
from swdelay.errors import ConfigurationError


def _fake_reproduction(out, plan):
    """A finished Reproduction with made-up numbers (no simulation)."""
    repro = R.Reproduction(out=out, plan=plan, N_c=1000)
    rows = []
    for c, d in R.TABLE_ROWS:
        rows.append({"controller": c, "dwell_knowledge": d, "discretization": "compat",
                     "h": plan.compat_h, "J": R.PAPER_J[(c, d)] + 0.25,
                     "paper_J": R.PAPER_J[(c, d)]})
        for h in plan.exact_h:
            rows.append({"controller": c, "dwell_knowledge": d, "discretization": "exact",
                         "h": h, "J": R.PAPER_J[(c, d)] - 10, "paper_J": R.PAPER_J[(c, d)]})
    repro.table = pd.DataFrame(rows, columns=R.TABLE_COLUMNS)
    repro.consistency = pd.DataFrame({"rel_diff": [3e-14], "max_abs_dx": [1e-15]})
    repro.theory = {"published": {"epsilon": 1.2509, "epsilon_star": 1.9687e-11,
                                  "tau_d_star": 21.0}}
    repro.searches = R.margin_searches(plan, 1000)
    for key, s in repro.searches.items():
        s.record(s.point(4 if key[1] == "own" else 70), True)
        s.record(s.point(5 if key[1] == "own" else 71), False)
    repro.margins = R.margin_table(repro.searches, {c: True for c in R.MISMATCH_CONTROLLERS})
    repro.figures = ["fig4_sigma"]
    repro.timings = {"total": 12.0}
    return repro


@pytest.fixture
def calls(monkeypatch):
    seen = []

    def fake(out, plan, progress=True, resume=True):
        seen.append((out, plan, progress))
        return _fake_reproduction(out, plan)

    monkeypatch.setattr(R, "reproduce", fake)
    return seen


def test_reproduce_is_registered_with_out_and_fast():
    args = build_parser().parse_args(["reproduce", "--out", "res", "--fast"])
    assert args.command == "reproduce" and args.fast and str(args.out) == "res"
    assert callable(args.func)
    assert not build_parser().parse_args(["reproduce", "--out", "res"]).fast


def test_out_is_required(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["reproduce", "--fast"])
    assert exc.value.code == 2
    assert "--out" in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "plan"), [(["--fast"], R.FAST), ([], R.FULL)])
def test_plan_selection_and_summary(tmp_path, calls, capsys, argv, plan):
    assert main(["reproduce", "--out", str(tmp_path), *argv]) == 0
    (out, used, progress), = calls
    assert out == tmp_path and used == plan and progress
    text = capsys.readouterr().out
    assert "Table 1 (J)" in text and "U2 no dwell" in text
    assert "368.25" in text                      # the compat J column
    assert "max rel. diff in J 3.0e-14" in text
    assert "eps*=1.9687e-11" in text
    assert "own: 0.4 % / 0.4 %; published: 7.0 % / 7.0 %" in text
    assert f"wrote {tmp_path}/report.md" in text


def test_workers_and_no_progress(tmp_path, calls):
    assert main(["reproduce", "--out", str(tmp_path), "--fast", "--workers", "1",
                 "--no-progress"]) == 0
    (_, used, progress), = calls
    assert used.workers == 1 and used.name == "fast" and not progress


def test_bad_workers_is_an_error(tmp_path, calls, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--workers", "0"]) == 2
    assert "--workers 0: expected >= 1" in capsys.readouterr().err
    assert calls == []


def test_configuration_errors_are_reported_not_raised(tmp_path, monkeypatch, capsys):
    def broken(out, plan, progress=True, resume=True):
        raise ConfigurationError("scenario 'paper': no such file")

    monkeypatch.setattr(R, "reproduce", broken)
    assert main(["reproduce", "--out", str(tmp_path), "--fast"]) == 2
    assert "swdelay reproduce: scenario 'paper'" in capsys.readouterr().err


def test_censored_margins_are_printed_with_at_least(tmp_path, capsys, monkeypatch):
    def fake(out, plan, progress=True, resume=True):
        repro = _fake_reproduction(out, plan)
        s = R.MarginSearch(1000, 1, [], cap=100)
        s.record(1100, True)
        repro.searches[("U1", "published", 1)] = s
        repro.margins.loc[(repro.margins["controller"] == "U1")
                          & (repro.margins["history"] == "published"), "margin_high"] = 0.1
        return repro

    monkeypatch.setattr(R, "reproduce", fake)
    assert main(["reproduce", "--out", str(tmp_path), "--fast"]) == 0
    assert "published: 7.0 % / >= 10.0 %" in capsys.readouterr().out


def test_fast_summary_prints_no_margins_and_says_why(tmp_path, capsys, monkeypatch):
    def fake(out, plan, progress=True, resume=True):
        repro = _fake_reproduction(out, plan)
        repro.margins, repro.searches = None, {}
        return repro

    monkeypatch.setattr(R, "reproduce", fake)
    assert main(["reproduce", "--out", str(tmp_path), "--fast"]) == 0
    text = capsys.readouterr().out
    assert "margins: not computed by --fast (its horizon cannot decide" in text
    assert "own:" not in text and "published:" not in text


def test_a_margin_whose_bracket_flips_with_the_horizon_says_so(tmp_path, capsys,
                                                               monkeypatch):
    def fake(out, plan, progress=True, resume=True):
        repro = _fake_reproduction(out, plan)
        repro.check = pd.DataFrame([{"controller": "U2", "history": "published",
                                     "side": "high", "ratio": 1.104, "decay_T": 0.45,
                                     "stable_T": True, "decay_check": 0.55,
                                     "stable_check": False}])
        return repro

    monkeypatch.setattr(R, "reproduce", fake)
    assert main(["reproduce", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    u2 = next(line for line in lines if line.strip().startswith("U2 ") and "own:" in line)
    assert "published: 7.0 % / 7.0 % (T-dependent: a bracket verdict flips at T = 70 s)" in u2
    u1 = next(line for line in lines if line.strip().startswith("U1 ") and "own:" in line)
    assert "T-dependent" not in u1


ROOT = Path(__file__).resolve().parents[2]


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "orchestrator", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def _one_line_error(proc, needle):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr


def test_a_users_own_report_is_never_replaced(tmp_path):
    mine = tmp_path / "report.md"
    mine.write_text("# my notes\n")
    proc = _cli("reproduce", "--fast", "--out", str(tmp_path), "--no-progress")
    _one_line_error(proc, "'report.md' exists and was not written by swdelay")
    assert mine.read_text() == "# my notes\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]   # no work began


@pytest.mark.parametrize(("target", "needle"), [("/proc/swdelay-out", "cannot create"),
                                                ("file", "is a file; expected a folder")])
def test_unusable_output_folders_fail_before_any_work(tmp_path, target, needle):
    if target == "file":
        (tmp_path / "file").write_text("x")
        target = str(tmp_path / "file")
    _one_line_error(_cli("reproduce", "--fast", "--out", target), needle)


def test_ctrl_c_during_reproduce_exits_130_with_one_line(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "reproduce", "--fast",
                             "--no-resume", "--no-progress", "--out", str(tmp_path / "r")],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    started = tmp_path / "r" / "mismatch_signal.csv"     # written just before the pool starts
    for _ in range(1200):
        if started.exists() or proc.poll() is not None:
            break
        time.sleep(0.1)
    time.sleep(2.0)                                       # the workers are simulating by then
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["swdelay reproduce: interrupted (finished runs are "
                                        "kept for a rerun)"]
    assert "Traceback" not in err and "Table 1" not in out
