"""The FMI Compliance Checker (modelica-tools/FMUComplianceChecker) with its defaults.

The checker is built by ``.ci/run`` and found through the environment variable
``FMUCHECK``; without it these tests skip with the reason.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from fmus import build_plant_fmu

CHECKER = os.environ.get("FMUCHECK", "")

pytestmark = pytest.mark.skipif(
    not (CHECKER and Path(CHECKER).is_file() and os.access(CHECKER, os.X_OK)),
    reason="FMUCHECK does not name an executable FMI Compliance Checker (fmuCheck.linux64); "
           ".ci/run builds one")


def _check(fmu: Path, workdir: Path) -> subprocess.CompletedProcess:
    return subprocess.run([CHECKER, str(fmu)], capture_output=True, text=True, timeout=600,
                          cwd=workdir)


@pytest.mark.parametrize("fmi_version", [2, 3])
@pytest.mark.parametrize("values", ["default", "paper"])
def test_compliance_checker_with_its_defaults(tmp_path, fmi_version, values):
    """No warning and no error, and the default experiment runs to its stop time."""
    from fmpy import read_model_description

    from orchestrator.scenario import Scenario

    spec = Scenario.load("paper").plant_spec() if values == "paper" else None
    path = build_plant_fmu(2, 1, 3, out=tmp_path / "plant.fmu", spec=spec,
                           fmi_version=fmi_version)
    proc = _check(path, tmp_path)
    log = proc.stderr
    if fmi_version == 3 and "not supported (fmiVersion=3.0)" in log:
        pytest.skip("this FMI Compliance Checker (FMI Library 2.0.3) reads FMI 1.0 and 2.0 "
                    "only: " + next(line for line in log.splitlines() if "fmiVersion" in line))
    assert proc.returncode == 0, log
    assert "FMU reported:\n\t0 warning(s) and error(s)" in log, log
    assert "Checker reported:\n\t0 Warning(s)\n\t0 Error(s)" in log, log
    rows = [line.split(",") for line in proc.stdout.strip().splitlines()]
    assert rows[0][:3] == ['"time"', '"x[1]"', '"x[2]"']
    stop = float(read_model_description(str(path)).defaultExperiment.stopTime)
    assert float(rows[-1][0]) == pytest.approx(stop, rel=1e-12)
