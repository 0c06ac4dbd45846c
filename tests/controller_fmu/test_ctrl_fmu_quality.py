"""The controller FMU's quality bar: fmpy validation, fmutool -check, the FMI Compliance
Checker with its defaults and with an input file of x and sigma, the model structure
(u depends directly on x and sigma) and only the FMI functions exported."""

from __future__ import annotations

import os
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from support.systems import paper_system, random_system

from fmus import plant_fmu
from fmus.controller.fmu import controller_fmu
from orchestrator import CoSimulation

CHECKER = os.environ.get("FMUCHECK", "")
needs_checker = pytest.mark.skipif(
    not (CHECKER and Path(CHECKER).is_file() and os.access(CHECKER, os.X_OK)),
    reason="FMUCHECK does not name an executable FMI Compliance Checker (fmuCheck.linux64); "
           ".ci/run builds one")
LAWS = [("U1", True), ("U2", False), ("exact", True)]


def _fmu(system, kind, dwell=True):
    py = system.python(kind, use_dwell_time=dwell)
    return py, controller_fmu(py.describe(), system.u_history)


@pytest.mark.parametrize("kind,dwell", LAWS)
def test_fmpy_validate_and_fmutool_check(kind, dwell):
    from fmpy.validation import validate_fmu

    _, path = _fmu(paper_system(), kind, dwell)
    assert validate_fmu(str(path)) == []
    proc = subprocess.run(["fmutool", "-input", str(path), "-check"], capture_output=True,
                          text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "ERROR" not in out.upper().replace("NO SEMANTIC ERROR", ""), out
    assert "No semantic error" in out, out


def test_model_structure_declares_direct_feedthrough():
    _, path = _fmu(random_system(), "U2")
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    names = [v.get("name") for v in root.iter("ScalarVariable")]
    index = {name: k for k, name in enumerate(names, start=1)}
    inputs = {index[f"x[{i}]"] for i in (1, 2, 3)} | {index["sigma"]}
    outputs = {names[int(u.get("index")) - 1]: {int(d) for d in u.get("dependencies").split()}
               for u in root.find("ModelStructure/Outputs")}
    assert set(outputs) == {"u[1]", "u[2]", "tau", "P[1]", "P[2]", "P[3]"}
    assert outputs["u[1]"] == outputs["u[2]"] == inputs
    assert outputs["tau"] == {index["sigma"]}
    cs = root.find("CoSimulation")
    assert cs.get("canHandleVariableCommunicationStepSize") == "false"


def test_exports_only_fmi2_functions(tmp_path):
    _, path = _fmu(paper_system(), "exact")
    with zipfile.ZipFile(path) as zf:
        ident = [n for n in zf.namelist() if n.startswith("binaries/linux64/")][0]
        so = tmp_path / "ctrl.so"
        so.write_bytes(zf.read(ident))
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                        text=True, check=True).stdout
    exported = {line.split()[-1] for line in nm.splitlines() if " T " in line}
    assert exported and all(name.startswith("fmi2") for name in exported), exported
    assert not any(name.startswith(("ctrl_", "plant_", "model_")) for name in exported)


def _check(args, workdir):
    return subprocess.run([CHECKER, *map(str, args)], capture_output=True, text=True,
                          timeout=600, cwd=workdir)


def _clean(log: str) -> None:
    assert "FMU reported:\n\t0 warning(s) and error(s)" in log, log
    # the only checker warning: the FMU declares a fixed communication step (h)
    assert "Checker reported:\n\t1 Warning(s)\n\t0 Error(s)" in log, log
    assert "does not support variable communication stepsize" in log, log


@needs_checker
@pytest.mark.parametrize("kind,dwell", LAWS)
def test_compliance_checker_with_its_defaults(tmp_path, kind, dwell):
    _, path = _fmu(paper_system(), kind, dwell)
    proc = _check([path], tmp_path)
    assert proc.returncode == 0, proc.stderr
    _clean(proc.stderr)


@needs_checker
@pytest.mark.parametrize("kind,dwell", LAWS)
def test_compliance_checker_with_an_input_file_reproduces_the_loop(tmp_path, kind, dwell):
    """Inputs x, sigma of a closed-loop run; the checker's u equals the loop's u.

    The checker reads the outputs after each step, so its row at t_{k+1} shows u_k, the
    control held over [t_k, t_{k+1}] (the FMU's timing rule, readme.md).
    """
    system = paper_system()
    py, path = _fmu(system, kind, dwell)
    spec = system.plant_spec()
    with CoSimulation(plant_fmu(spec)) as sim:
        run = sim.run(py, system.signal, h=system.h, T=0.6, start_values=spec.start_values())
    df = run.df
    rows = ['"time","x[1]","x[2]","sigma"']
    rows += [f"{float(t)!r},{float(a)!r},{float(b)!r},{int(s)}"
             for t, a, b, s in zip(df["time"], df["x[1]"], df["x[2]"], df["sigma"])]
    (tmp_path / "in.csv").write_text("\n".join(rows) + "\n")
    proc = _check(["-i", "in.csv", path], tmp_path)
    assert proc.returncode == 0, proc.stderr
    _clean(proc.stderr)
    out = np.genfromtxt(proc.stdout.splitlines(), delimiter=",", skip_header=1)
    assert out.shape[0] == 501                     # 0 .. 500 h, the DefaultExperiment
    u_loop = df["u[1]"].to_numpy()
    np.testing.assert_allclose(out[1:, 0], df["time"].to_numpy()[1:501], rtol=0, atol=1e-12)
    err = np.max(np.abs(out[1:, 1] - u_loop[:500])) / np.max(np.abs(u_loop[:500]))
    assert err < 1e-12, err
