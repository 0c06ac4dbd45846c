"""Smoke test of benchmarks/controller_core.py: it runs and prints one row per case.

No assertion on wall-clock times (the machine is shared); only that every case ran and
every ratio column holds a ratio.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RATIO = re.compile(r"^\d[\d,]*(\.\d+)?x$")


@pytest.mark.slow
@pytest.mark.timeout(900, method="thread")
def test_quick_benchmark_prints_every_case():
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "controller_core.py"),
                           "--quick"], capture_output=True, text=True, timeout=880, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    rows = [line.split("|")[1:-1] for line in proc.stdout.splitlines()
            if line.startswith("|") and not line.startswith("|---")]
    header, body = rows[0], rows[1:]
    assert [c.strip() for c in header][-2:] == ["python / c call", "python / c core"]
    assert {(r[0].strip(), r[1].strip()) for r in body} == {
        (law, N) for law in ("U1", "U2", "exact") for N in ("1000", "10000")}
    for row in body:
        assert all(RATIO.match(cell.strip()) for cell in row[-2:]), row
        assert all(float(cell) > 0 for cell in row[2:5]), row
