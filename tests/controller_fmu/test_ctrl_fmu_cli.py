"""``swdelay build-controller-fmu`` and ``swdelay export-ssp`` (run as ``python3 -m
orchestrator`` from the repository root): outputs, and one-line errors with exit code 2."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, env=dict(os.environ))


def test_build_controller_fmu_writes_a_valid_fmu(tmp_path):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    out = tmp_path / "ctrl.fmu"
    proc = _cli("build-controller-fmu", "paper", "--controller", "U2", "--no-dwell", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(out)
    assert validate_fmu(str(out)) == []
    md = read_model_description(str(out))
    start = {v.name: v.start for v in md.modelVariables}
    assert start["use_dwell_time"] in ("0", 0)
    assert md.coSimulation.modelIdentifier == "swdelay_controller_u2_n2_m1_p3"


def test_build_controller_fmu_fmi3(tmp_path):
    from fmpy import read_model_description

    out = tmp_path / "ctrl3.fmu"
    proc = _cli("build-controller-fmu", "paper", "--fmi-version", "3", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert read_model_description(str(out)).fmiVersion == "3.0"


def test_export_ssp_writes_a_valid_package(tmp_path):
    out = tmp_path / "loop.ssp"
    proc = _cli("export-ssp", "paper", "--controller", "exact", "-o", out)
    assert proc.returncode == 0, proc.stderr
    with zipfile.ZipFile(out) as zf:
        assert "resources/controller.fmu" in zf.namelist()


@pytest.mark.parametrize("args,message", [
    (["build-controller-fmu", "paper", "--set", "controller.delay=1.0005"],
     "not a multiple of the step h"),
    (["build-controller-fmu", "no-such-scenario"], "no such file and no shipped scenario"),
    (["export-ssp", "paper", "--set", "plant.D=0.001"], "must exceed the step h"),
])
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, args, message):
    proc = _cli(*args, "-o", tmp_path / "out")
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_existing_files_are_not_overwritten(tmp_path):
    foreign = tmp_path / "mine.fmu"
    foreign.write_text("not an FMU")
    proc = _cli("build-controller-fmu", "paper", "-o", foreign)
    assert proc.returncode == 2 and "refusing to overwrite" in proc.stderr
    assert foreign.read_text() == "not an FMU"
    ssp = tmp_path / "loop.ssp"
    ssp.write_text("keep")
    proc = _cli("export-ssp", "paper", "-o", ssp)
    assert proc.returncode == 2 and "refusing to overwrite" in proc.stderr
    assert ssp.read_text() == "keep"


def test_simulate_with_the_controller_fmu_equals_the_python_controller():
    """``simulate(..., controller_fmu=True)``: the same J as the Python controller (which
    builds its tables with scipy's expm, the FMU with the plant's: a few 1e-12 apart)."""
    from orchestrator.simulate import simulate

    a = simulate("paper", controller="U2")
    b = simulate("paper", controller="U2", controller_fmu=True)
    assert b.attrs["controller"]["engine"] == "fmu"
    assert abs(b.cost() - a.cost()) <= 1e-11 * a.cost()


def test_simulate_cli_controller_fmu():
    proc = _cli("simulate", "paper", "--controller", "exact", "--controller-fmu", "-q")
    assert proc.returncode == 0, proc.stderr
    assert "J" in proc.stdout and "stable" in proc.stdout, proc.stdout
    proc = _cli("simulate", "paper", "--controller", "no-such-law", "--controller-fmu", "-q")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
