"""The import boundaries of the layers, checked in fresh interpreters.

``swdelay`` is the base every package may import and imports none of them; ``fmus``
imports neither ``controllers`` nor ``orchestrator``; ``controllers`` imports neither
``fmus`` nor ``orchestrator`` nor fmpy; and cvxpy (seconds to import) is loaded only when
a convex averaging (8)-(9) is solved: not by the command line, not by the controllers,
not by building the paper scenario's controller (its averages are given in the file).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WATCHED = ("swdelay", "fmus", "controllers", "orchestrator", "fmpy", "cvxpy")

#: Imports every module of a package, then prints the watched top-level packages loaded.
PROBE = """
import importlib, json, pkgutil, sys
for name in {packages!r}:
    pkg = importlib.import_module(name)
    for info in pkgutil.walk_packages(getattr(pkg, "__path__", []), name + "."):
        if {all_modules!r}:
            importlib.import_module(info.name)
{extra}
print(json.dumps(sorted({{m.split(".")[0] for m in sys.modules}} & set({watched!r}))))
"""


def loaded(packages, *, all_modules=True, extra="") -> set[str]:
    """The watched top-level packages present after importing ``packages`` afresh."""
    code = PROBE.format(packages=tuple(packages), all_modules=all_modules, extra=extra,
                        watched=WATCHED)
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return set(json.loads(proc.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("package, forbidden", [
    ("swdelay", {"fmus", "controllers", "orchestrator", "fmpy", "cvxpy"}),
    ("fmus", {"controllers", "orchestrator", "cvxpy"}),
    ("controllers", {"fmus", "orchestrator", "fmpy", "cvxpy"}),
])
def test_every_module_of_a_layer_keeps_to_its_imports(package, forbidden):
    got = loaded([package])
    assert package in got
    assert not got & forbidden, f"importing {package} loaded {sorted(got & forbidden)}"


def test_the_command_line_does_not_import_cvxpy():
    got = loaded(["orchestrator.cli"], all_modules=False)
    assert "orchestrator" in got and "cvxpy" not in got


def test_a_scenario_without_convex_averaging_does_not_import_cvxpy():
    extra = """
from orchestrator.scenario import Scenario
for kind in ("U1", "U2", "exact", "state-feedback"):
    Scenario.load("paper").controller(kind)
"""
    got = loaded(["orchestrator.cli"], all_modules=False, extra=extra)
    assert "controllers" in got and "cvxpy" not in got


def test_the_probe_sees_cvxpy_when_an_averaging_is_solved():
    """The check above can fail: solving (8) does load cvxpy in the same probe."""
    extra = """
from controllers.design import average_matrices
average_matrices([[[0.0], [1.0]], [[0.0], [1.1]]])
"""
    assert "cvxpy" in loaded(["controllers"], all_modules=False, extra=extra)
