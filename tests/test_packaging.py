"""Packaging metadata: license files, SPDX string, pins, citation, ``--version``."""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
from pathlib import Path

import pytest

import swdelay

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _requirement(name: str, group: list[str]) -> str:
    (req,) = [r for r in group if re.match(rf"{name}\b", r, re.I)]
    return req


def test_license_is_an_spdx_expression_with_its_files():
    project = PROJECT["project"]
    assert project["license"] == "BSD-3-Clause"
    assert "BSD 3-Clause License" in (ROOT / "LICENSE").read_text()
    assert set(project["license-files"]) == {"LICENSE", "NOTICE"}
    build = PROJECT["build-system"]["requires"]
    assert _requirement("setuptools", build) == "setuptools>=77"   # SPDX license support
    assert not any(c.startswith("License ::") for c in project["classifiers"])


def test_notice_carries_the_fmi_headers_license():
    notice = (ROOT / "NOTICE").read_text()
    headers = sorted((ROOT / "fmus" / "common" / "include").glob("*.h"))
    assert len(headers) == 6, headers            # FMI 2.0 and 3.0: three headers each
    for header in headers:
        assert f"fmus/common/include/{header.name}" in notice
        assert "2-Clause BSD License" in header.read_text()
    assert 'Modelica Association Project "FMI"' in notice


def test_pins_match_what_is_installed():
    test_deps = PROJECT["project"]["optional-dependencies"]["test"]
    ruff = _requirement("ruff", test_deps)
    assert re.fullmatch(r"ruff==[\d.]+", ruff)
    try:
        assert ruff == f"ruff=={importlib.metadata.version('ruff')}"
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("ruff is not installed")
    fmpy = _requirement("fmpy", PROJECT["project"]["dependencies"])
    assert "<" in fmpy, "fmpy needs an upper bound: fmi_glue.py uses FMU2Slave._functions"
    low, high = re.fullmatch(r"fmpy>=([\d.]+),<([\d.]+)", fmpy).groups()
    version = tuple(int(v) for v in importlib.metadata.version("fmpy").split(".")[:3])
    assert tuple(map(int, low.split("."))) <= version < tuple(map(int, high.split(".")))


def test_citation_cites_the_paper():
    text = (ROOT / "CITATION.cff").read_text()
    assert text.startswith("cff-version: 1.2.0")
    for want in ("arXiv:2506.03908", "family-names: Katsanikakis",
                 "family-names: Bekiaris-Liberis", "Average or Averaging Predictor Feedbacks"):
        assert want in text, want


def test_slow_marker_and_fast_loop_are_declared():
    ini = PROJECT["tool"]["pytest"]["ini_options"]
    assert "--strict-markers" in ini["addopts"]
    assert any(m.startswith("slow:") and 'not slow' in m for m in ini["markers"])


def test_cli_version():
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "--version"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"swdelay {swdelay.__version__}"
