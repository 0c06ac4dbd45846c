"""Two plants of different sizes statically linked into one C program (FMI2_FUNCTION_PREFIX)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fmus import build as fb
from fmus.spec import PlantSpec
from fmus.variables import fmi2_value_references

HERE = Path(__file__).resolve().parent
WARN = ["-std=c99", "-O1", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
SIZES = ((2, 1, 3), (3, 2, 2))

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def _objects(dims, root: Path, prefix: bool) -> tuple[Path, list[Path]]:
    spec = PlantSpec.default(*dims)
    src = root / fb.model_identifier(*dims)
    fb.write_sources(spec, fb.guid_for(spec), src)
    flags = [f"-DFMI2_FUNCTION_PREFIX={fb.model_identifier(*dims)}_"] if prefix else []
    objs = []
    for c in fb.C_SOURCES:
        obj = src / (Path(c).stem + ".o")
        subprocess.run(["gcc", *WARN, *flags, "-I.", "-c", c, "-o", obj.name], cwd=src,
                       check=True, capture_output=True)
        objs.append(obj)
    return src, objs


def _link(root: Path, prefix: bool):
    built = [_objects(dims, root, prefix) for dims in SIZES]
    exe = root / "two_plants"
    cmd = ["gcc", *WARN, f"-I{built[0][0]}", str(HERE / "two_plants.c"),
           *(str(o) for _, objs in built for o in objs), "-o", str(exe), "-lm"]
    return built, exe, subprocess.run(cmd, capture_output=True, text=True)


def _defined_globals(objs) -> set[str]:
    out = subprocess.run(["nm", "--defined-only", "-g", *map(str, objs)], capture_output=True,
                         text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if len(line.split()) == 3}


def test_two_sizes_link_and_step_side_by_side(tmp_path):
    built, exe, proc = _link(tmp_path, prefix=True)
    assert proc.returncode == 0, proc.stderr
    for dims, (_, objs) in zip(SIZES, built):
        prefix = fb.model_identifier(*dims) + "_"
        symbols = _defined_globals(objs)
        assert "fmi2DoStep" not in symbols and prefix + "fmi2DoStep" in symbols
        assert not [s for s in symbols if not s.startswith(prefix)], symbols
    args = []
    for dims in SIZES:
        spec = PlantSpec.default(*dims)
        vr = fmi2_value_references(*dims)
        args += [fb.guid_for(spec), str(vr["D"]), str(vr["u[1]"]), str(vr["x[1]"])]
    run = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    lines = {line.split()[0]: np.array(line.split()[1:], dtype=float)
             for line in run.stdout.splitlines()}
    # Default plants are delayed integrators, x_c(t) = int_0^t u_c(s - D) ds with u = 1.
    np.testing.assert_allclose(lines["A"], [1.0 - 0.25, 0.0, 1.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lines["B"], [0.5, 0.5, 0.0, 1.0], rtol=0, atol=1e-12)


def test_without_the_prefix_the_link_fails(tmp_path):
    """The control: the same two plants without FMI2_FUNCTION_PREFIX clash."""
    _, _, proc = _link(tmp_path, prefix=False)
    assert proc.returncode != 0
    assert "multiple definition of `fmi2DoStep'" in proc.stderr
