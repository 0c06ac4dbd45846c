"""`swdelay reproduce --out DIR [--fast]`: parsing, plan selection, printed summary, errors."""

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

    def fake(out, plan, progress=True):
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
    def broken(out, plan, progress=True):
        raise ConfigurationError("scenario 'paper': no such file")

    monkeypatch.setattr(R, "reproduce", broken)
    assert main(["reproduce", "--out", str(tmp_path), "--fast"]) == 1
    assert "swdelay reproduce: scenario 'paper'" in capsys.readouterr().err


def test_censored_margins_are_printed_with_at_least(tmp_path, capsys, monkeypatch):
    def fake(out, plan, progress=True):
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
