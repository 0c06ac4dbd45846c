"""Zero leaks over 1000 instantiate/initialize/step/state/free cycles, FMI 2 and FMI 3 glue.

Runs tests/fmu/leak_check.py (valgrind memcheck and ASan + UBSan on a C harness linked
with the FMU sources); skipped when neither tool works on this machine.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent / "leak_check.py"


@pytest.mark.slow
@pytest.mark.timeout(300, method="thread")
def test_no_leaks_valgrind_and_asan():
    proc = subprocess.run([sys.executable, str(SCRIPT), "--cycles", "1000"],
                          capture_output=True, text=True, timeout=280)
    out = proc.stdout + proc.stderr
    if proc.returncode == 77:
        pytest.skip(f"neither valgrind nor ASan is usable here:\n{out}")
    assert proc.returncode == 0, out
    assert "allocs" in out and "fmi3 cycles 1000" in out, out
    assert "failures 1" not in out and out.count("failures 0") >= 2, out
    for tool in ("valgrind", "asan"):
        if f"{tool}: not available" not in out:
            for version in (2, 3):
                assert f"{tool} FMI {version}: exit code 0" in out, out
