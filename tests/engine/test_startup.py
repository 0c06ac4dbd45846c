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
