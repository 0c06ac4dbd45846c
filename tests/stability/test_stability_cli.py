"""``swdelay stability``: the files, the JSON schema, and every bad input as rc 2."""

import json

import pytest

from orchestrator.cli import main

COARSE = ["--h", "0.02", "--margin-h", "0.02", "--map-h", "0.05", "--fine-h", "0.025"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("stability")
    assert main(["stability", "paper", "--out", str(out), *COARSE]) == 0
    return out


def test_writes_json_markdown_and_figures(run_dir):
    for name in ("stability.json", "stability.md", "figures/stability_map.png",
                 "figures/frozen_margins.png"):
        assert (run_dir / name).stat().st_size > 0
    md = (run_dir / "stability.md").read_text()
    assert "Theorem 1's conservatism" in md and "41.14" in md


def test_json_schema(run_dir):
    data = json.loads((run_dir / "stability.json").read_text())
    assert data["h"] == 0.02
    assert set(data["min_dwell"]) == {"U1", "U2", "exact"}
    keys = {"controller", "mode", "history", "rho", "rate", "margin_low", "margin_high"}
    assert len(data["frozen"]) == 3 * 3 * 2
    for row in data["frozen"]:
        assert set(row) == keys
        assert row["mode"] in (1, 2, 3)
        # a margin exists exactly when the frozen mode is stable at D = D_c
        assert (row["margin_low"] is None) == (row["rho"] >= 1.0)
    assert {"maps", "paper_box", "largest_bar_tau_d", "convergence", "grid"} <= set(
        data["periodic"])


def test_fmu_cross_checks_agree_with_the_spectra(run_dir):
    cc = json.loads((run_dir / "stability.json").read_text())["crosscheck"]
    assert len(cc["frozen"]) == 3 and len(cc["periodic"]) >= 3
    for r in cc["frozen"]:
        assert r["status"] == "ok" and r["rel_diff"] < 0.02, r
    for r in cc["periodic"]:
        assert r["status"] == "ok" and r["agrees"], r


def test_refuses_to_overwrite_without_force(run_dir, capsys):
    assert main(["stability", "paper", "--out", str(run_dir), *COARSE]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "use --force" in err[0]


@pytest.mark.parametrize("argv, match", [
    (["paper", "--h", "-1"], "--h: '-1' is not a positive finite number"),
    (["paper", "--h", "abc"], "--h: 'abc' is not a number"),
    (["paper", "--h", "0.003"], "D_c = 1 is not a multiple"),
    (["paper", "--map-h", "0.07"], "map_h = 0.07"),
    (["no-such-scenario"], "no-such-scenario"),
])
def test_bad_input_is_one_line_rc_2(tmp_path, capsys, argv, match):
    code = main(["stability", *argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and match in err[0], err
    assert not (tmp_path / "out" / "stability.json").exists()


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["stability", "paper", "--out", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err
