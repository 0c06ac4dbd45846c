"""``swdelay build-fmu`` and ``swdelay validate`` through the command line."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

ROOT = Path(__file__).resolve().parents[2]


def swdelay(*args, cache: Path, timeout: float = 300):
    env = {**os.environ, "SWDELAY_CACHE": str(cache)}
    return subprocess.run([sys.executable, "-m", "orchestrator", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    out = tmp / "p.fmu"
    proc = swdelay("build-fmu", "--states", "2", "--inputs", "1", "--modes", "3", "-o",
                   str(out), cache=tmp / "cache")
    assert proc.returncode == 0, proc.stderr
    return tmp, out, proc


def test_build_fmu_then_validators(built):
    tmp, out, proc = built
    assert proc.stdout.strip() == str(out)
    assert validate_fmu(str(out)) == []
    check = subprocess.run(["fmutool", "-input", str(out), "-check"], capture_output=True,
                           text=True, timeout=300)
    assert check.returncode == 0 and "No semantic error" in check.stdout + check.stderr


def test_validate_ok(built):
    tmp, out, _ = built
    proc = swdelay("validate", str(out), cache=tmp / "cache")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"{out}: OK"


def test_validate_reports_each_problem(built, tmp_path):
    _, out, _ = built
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(out) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'canSerializeFMUstate="true"',
                                    b'canSerializeFMUstate="false"')
            if not item.filename.endswith(".so"):
                zout.writestr(item, data)
    proc = swdelay("validate", str(broken), cache=tmp_path)
    assert proc.returncode == 1
    assert "canSerializeFMUstate" in proc.stderr
    assert "swdelay_plant_n2_m1_p3.so is missing" in proc.stderr
    assert "2 problem(s)" in proc.stderr


def test_validate_missing_file(tmp_path):
    proc = swdelay("validate", str(tmp_path / "nope.fmu"), cache=tmp_path)
    assert proc.returncode == 1 and "no such file" in proc.stderr


def test_build_fmu_with_spec(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text('[plant]\nD = 0.25\nx0 = [1.0]\n'
                        '[[plant.modes]]\nA = [[-1.0]]\nB = [[1.0]]\n'
                        '[[plant.modes]]\nA = [[0.5]]\nB = [[2.0]]\n')
    out = tmp_path / "s.fmu"
    proc = swdelay("build-fmu", "--states", "1", "--inputs", "1", "--modes", "2", "--spec",
                   str(scenario), "-o", str(out), cache=tmp_path / "cache")
    assert proc.returncode == 0, proc.stderr
    from fmpy import read_model_description
    start = {v.name: v.start for v in read_model_description(str(out)).modelVariables}
    assert float(start["D"]) == 0.25 and float(start["A[2,1,1]"]) == 0.5


@pytest.mark.parametrize(("args", "match"), [
    (("--states", "2", "--inputs", "1", "--modes", "2"), "spec has (n, m, p) = (1, 1, 2)"),
    (("--states", "0", "--inputs", "1", "--modes", "1"), None),
])
def test_build_fmu_errors(tmp_path, args, match):
    scenario = tmp_path / "s.toml"
    scenario.write_text('[plant]\nD = 0.25\n[[plant.modes]]\nA = [[-1.0]]\nB = [[1.0]]\n'
                        '[[plant.modes]]\nA = [[0.5]]\nB = [[2.0]]\n')
    extra = ("--spec", str(scenario)) if match else ()
    proc = swdelay("build-fmu", *args, *extra, "-o", str(tmp_path / "x.fmu"),
                   cache=tmp_path / "cache")
    assert proc.returncode == 2
    assert (match or "n_states: 0 is not an integer >= 1") in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_build_fmu_spec_by_shipped_name_and_sizes_from_it(tmp_path):
    out = tmp_path / "paper.fmu"
    proc = swdelay("build-fmu", "--spec", "paper", "-o", str(out), cache=tmp_path / "cache")
    assert proc.returncode == 0, proc.stderr
    from fmpy import read_model_description
    md = read_model_description(str(out))
    assert md.coSimulation.modelIdentifier == "swdelay_plant_n2_m1_p3"
    start = {v.name: v.start for v in md.modelVariables}
    assert float(start["A[1,2,2]"]) == 2.0 and float(start["x0[2]"]) == -1.0


def test_build_fmu_refuses_to_overwrite_a_foreign_file(tmp_path):
    out = tmp_path / "notes.fmu"
    out.write_text("my notes")
    args = ("build-fmu", "-n", "1", "-m", "1", "-p", "1", "-o", str(out))
    proc = swdelay(*args, cache=tmp_path / "cache")
    assert proc.returncode == 2 and out.read_text() == "my notes"
    assert proc.stderr.strip() == (f"swdelay build-fmu: {out}: exists and is not an FMU "
                                   "written by swdelay; refusing to overwrite it (use --force)")
    assert swdelay(*args, "--force", cache=tmp_path / "cache").returncode == 0
    assert zipfile.is_zipfile(out)


def test_unwritable_cache_is_one_line_rc_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    proc = swdelay("build-fmu", "-n", "1", "-m", "1", "-p", "1", "-o", str(tmp_path / "x.fmu"),
                   cache=blocker)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"swdelay build-fmu: FMU cache {blocker}/fmus: not writable (Not a directory); set "
        "SWDELAY_CACHE to a writable directory"]


def test_cache_list_and_clear(built):
    tmp, _, _ = built
    listed = swdelay("cache", "list", cache=tmp / "cache")
    assert listed.returncode == 0 and listed.stdout.count(".fmu") == 1
    cleared = swdelay("cache", "clear", cache=tmp / "cache")
    assert cleared.stdout.strip() == f"{tmp / 'cache' / 'fmus'}: removed 1 FMU(s)"
    assert swdelay("cache", "list", cache=tmp / "cache").stdout == ""


def test_build_fmu_fmi_version_3(tmp_path):
    out = tmp_path / "p3.fmu"
    proc = swdelay("build-fmu", "--spec", "paper", "--fmi-version", "3", "-o", str(out),
                   cache=tmp_path / "cache")
    assert proc.returncode == 0, proc.stderr
    from fmpy import read_model_description
    md = read_model_description(str(out))
    assert md.fmiVersion == "3.0" and validate_fmu(str(out)) == []
    bad = swdelay("build-fmu", "-n", "1", "-m", "1", "-p", "1", "--fmi-version", "4", "-o",
                  str(tmp_path / "x.fmu"), cache=tmp_path / "cache")
    assert bad.returncode == 2 and "invalid choice: 4" in bad.stderr
