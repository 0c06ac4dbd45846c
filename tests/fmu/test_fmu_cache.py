"""One FMU per size, reproducible bytes, file modes, damaged and unwritable caches, defaults."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from plant_helpers import ERROR, OK

from fmus import PlantSpec, build_plant_fmu, packaging, plant_fmu
from fmus import build as fb
from swdelay.errors import ConfigurationError

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh, empty FMU cache for one test."""
    monkeypatch.setenv("SWDELAY_CACHE", str(tmp_path / "cache"))
    fb._memo.clear()
    yield tmp_path / "cache" / "fmus"
    fb._memo.clear()


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_new_plant_values_never_compile(cache):
    """``simulate`` with --set plant.D=... for three values: one FMU in the cache."""
    from orchestrator.simulate import simulate

    results = [simulate("paper", {"plant.D": D, "controller.delay": D, "simulation.T": 0.05})
               for D in (0.9, 1.0, 1.1)]
    assert all(r.ok for r in results)
    assert [p.name for p in fb.cached_fmus()] == [plant_fmu(PlantSpec.default(2, 1, 3)).name]
    assert len({r.attrs["start_values"]["D"] for r in results}) == 3   # the values differ


def test_two_builds_give_equal_bytes(cache, tmp_path, monkeypatch):
    """Issue 10 keys results by the FMU's sha256: two builds must give the same digest."""
    spec = PlantSpec(A=[[[0.0, 1.0], [-1.0, 0.0]]], B=[[[0.0], [1.0]]], D=0.3)
    first = [sha256(plant_fmu(spec)), sha256(build_plant_fmu(2, 1, 1, spec=spec))]
    monkeypatch.setenv("SWDELAY_CACHE", str(tmp_path / "other-cache"))
    fb._memo.clear()
    second = [sha256(plant_fmu(spec)), sha256(build_plant_fmu(2, 1, 1, spec=spec))]
    assert (tmp_path / "other-cache" / "fmus").is_dir()
    assert first == second
    assert first[0] != first[1]                 # baking the values in is another FMU
    with zipfile.ZipFile(plant_fmu(spec)) as zf:
        infos = zf.infolist()
    assert [i.filename for i in infos] == sorted(i.filename for i in infos)
    assert {i.date_time for i in infos} == {packaging.ZIP_EPOCH}


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600)])
def test_file_mode_follows_the_umask(cache, tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        out = build_plant_fmu(1, 2, 1, out=tmp_path / f"u{umask:o}.fmu")
    finally:
        os.umask(old)
    assert out.stat().st_mode & 0o777 == mode
    assert plant_fmu(PlantSpec.default(1, 2, 1)).stat().st_mode & 0o777 == mode


def test_damaged_cached_fmu_is_rebuilt_with_a_warning(cache):
    spec = PlantSpec.default(1, 1, 2)
    path = plant_fmu(spec)
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])
    fb._memo.clear()                                # a new process
    with pytest.warns(RuntimeWarning, match=f"cached FMU {path} is damaged; rebuilding it"):
        again = plant_fmu(spec)
    assert again == path and path.read_bytes() == good


def test_unwritable_cache_is_a_configuration_error(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("SWDELAY_CACHE", str(blocker))
    fb._memo.clear()
    with pytest.raises(ConfigurationError, match=f"FMU cache {blocker}/fmus: not writable"):
        plant_fmu(PlantSpec.default(1, 1, 1))


def test_output_is_not_overwritten_unless_ours_or_forced(cache, tmp_path):
    foreign = tmp_path / "precious.fmu"
    foreign.write_bytes(b"somebody else's file")
    with pytest.raises(ConfigurationError, match="refusing to overwrite it"):
        build_plant_fmu(1, 1, 1, out=foreign)
    assert foreign.read_bytes() == b"somebody else's file"
    build_plant_fmu(1, 1, 1, out=foreign, force=True)
    assert zipfile.is_zipfile(foreign)
    build_plant_fmu(1, 1, 2, out=foreign)           # ours: replaced without --force
    assert read_model_description(str(foreign)).coSimulation.modelIdentifier.endswith("_p2")


def test_cache_clear(cache):
    plant_fmu(PlantSpec.default(1, 1, 1))
    plant_fmu(PlantSpec.default(1, 1, 2))
    assert len(fb.cached_fmus()) == 2
    assert fb.clear_cache() == 2
    assert fb.cached_fmus() == []
    assert plant_fmu(PlantSpec.default(1, 1, 1)).is_file()      # rebuilt on demand


# ------------------------------------------------------------------ defaults and metadata
def _fmpy_cli() -> list[str]:
    exe = shutil.which("fmpy")
    return [exe] if exe else [sys.executable, "-m", "fmpy.command_line"]


@pytest.mark.parametrize("baked", [False, True], ids=["default-values", "paper-values"])
def test_fmpy_simulate_with_no_options_succeeds(cache, tmp_path, baked):
    """The DefaultExperiment and default inputs run in a tool that knows nothing else.

    The paper's plant is open-loop unstable: with u = 0 its free response crosses
    max_state_norm = 1e10 at t = 9.23 s, so its DefaultExperiment stops earlier.
    """
    from orchestrator.scenario import Scenario

    spec = Scenario.load("paper").plant_spec() if baked else None
    path = build_plant_fmu(2, 1, 3, out=tmp_path / "plant.fmu", spec=spec)
    out = tmp_path / "result.csv"
    proc = subprocess.run([*_fmpy_cli(), "simulate", str(path), "--output-file", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    md = read_model_description(str(path))
    stop = float(md.defaultExperiment.stopTime)
    assert stop == (8.95 if baked else 10.0)
    last = out.read_text().strip().splitlines()[-1].split(",")
    assert float(last[0]) == pytest.approx(stop)


def test_metadata_and_documentation(cache):
    from fmus.description import BUILDER_DATE

    path = plant_fmu(PlantSpec.default(2, 1, 3))
    md = read_model_description(str(path))
    assert md.version and md.author and md.license == "BSD-3-Clause"
    assert md.copyright.startswith("Copyright")
    assert md.generationTool.startswith("swdelay fmus/build.py")
    assert md.generationDateAndTime == BUILDER_DATE
    with zipfile.ZipFile(path) as zf:
        html = zf.read("documentation/index.html").decode()
        readme = zf.read("documentation/readme.md").decode()
    assert html.startswith("<!DOCTYPE html>") and "<h1>swdelay plant FMU</h1>" in html
    assert "<table>" in html and readme.splitlines()[0] == "# swdelay plant FMU"


def test_declared_limits_are_the_accepted_ones(make_plant, fmu213):
    """min/max in the XML are exactly what ExitInitializationMode accepts."""
    by = {v.name: v for v in fmu213.md.modelVariables}
    assert by["D"].min is None and by["max_state_norm"].min is None    # > 0, not >= 0
    for name in ("integrator", "max_buffer_samples"):
        lo, hi = int(by[name].min), int(by[name].max)
        for value, want in ((lo, OK), (hi, OK), (lo - 1, ERROR), (hi + 1, ERROR)):
            plant = make_plant(fmu213)
            plant.fmu.setupExperiment(startTime=0.0)
            plant.fmu.enterInitializationMode()
            plant.set_values({name: value})
            assert plant.call("fmi2ExitInitializationMode") == want, (name, value)
    plant = make_plant(fmu213)
    plant.fmu.setupExperiment(startTime=0.0)
    plant.fmu.enterInitializationMode()
    plant.set_values({"D": 0.0})
    plant.expect_error("fmi2ExitInitializationMode", match="D = 0 must be a finite number > 0")
