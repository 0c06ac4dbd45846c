"""Start-up: the CLI and a run without convex averaging never import cvxpy.

cvxpy costs seconds to import; it must load only when a convex averaging is solved. The
oracle is ``sys.modules`` of a fresh interpreter. (The start-up *time* is printed by
``benchmarks/run.py``; tests never assert on time.)
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

PROBE = """
import sys
import orchestrator.cli
from orchestrator.cli import main
from orchestrator.simulate import simulate
for name in ("U1", "U2", "exact"):
    for engine in ("python", "compiled"):
        assert simulate("paper", controller=name, simulation__T=0.05, engine=engine).ok
print("cvxpy" in sys.modules)
"""


def test_cli_and_runs_without_convex_averaging_do_not_import_cvxpy():
    proc = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


LIST_PROBE = """
import runpy
import sys
sys.argv = ["swdelay", "scenario", "list"]
try:
    runpy.run_module("orchestrator", run_name="__main__")
except SystemExit as exc:
    assert not exc.code, exc.code
print(sorted(name for name in ("scipy", "cvxpy", "pandas", "fmpy") if name in sys.modules))
"""


def test_scenario_list_validates_every_scenario_without_scipy():
    """``swdelay scenario list`` loads (and so validates) each shipped scenario, which
    consults the controller registry; neither that nor the CLI imports scipy (about
    0.3 s), cvxpy, pandas or fmpy: scipy loads with the first zero-order hold or design."""
    proc = subprocess.run([sys.executable, "-c", LIST_PROBE], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert any(line.startswith("paper ") for line in lines)
    assert lines[-1] == "[]"
