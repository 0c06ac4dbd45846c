"""benchmarks/instructions.py: instructions per step under valgrind.

The parsing of callgrind's dump files and the difference of the two runs are checked on
made-up dumps; one real run (when valgrind is on the machine) must order the loops as
their designs do: compiled < the floor < the loop with the C core, and the floor < the
Python loop without the prediction < with it < naive. (Whether the C core through ctypes
or the float step in Python costs less is not a design property: since 2026-12-24 they
are within a few per cent of each other at U1's paper sizes.) Nothing here depends on
the machine's speed: the counts are instructions, not times.
"""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:   # benchmarks/ is not part of the installed package
    sys.path.insert(0, str(ROOT))

from benchmarks.instructions import _totals, per_step  # noqa: E402

SCRIPT = ROOT / "benchmarks" / "instructions.py"


def _dump(path: Path, label: str, total: int) -> None:
    path.write_text(f"version: 1\ncreator: callgrind-3.19.0\ncmd: python3\n"
                    f"desc: Trigger: Client Request: {label}\n\nevents: Ir\n"
                    f"summary: {total}\n")


def test_the_dumps_of_the_two_runs_give_the_instructions_per_step(tmp_path):
    _dump(tmp_path / "cg.out.1", "U1 python|1000", 60_000_000)
    _dump(tmp_path / "cg.out.2", "U1 python|2000", 110_000_000)
    _dump(tmp_path / "cg.out.3", "floor python|1000", 5_000_000)
    (tmp_path / "cg.out").write_text("totals: 123\n")       # the final dump: no label
    found = _totals(tmp_path)
    assert found == {"U1 python": {1000: 60_000_000, 2000: 110_000_000},
                     "floor python": {1000: 5_000_000}}
    assert per_step(found["U1 python"]) == 50_000.0


@pytest.mark.parametrize(("args", "message"), [
    (["--steps", "200"], "--steps 200: at least D/h = 1000"),
    (["V1"], "controllers are U1, U2 and exact, not V1"),
])
def test_bad_arguments_are_one_line_each(args, message):
    proc = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert message in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None
                    or not Path("/usr/include/valgrind/callgrind.h").is_file(),
                    reason="needs valgrind and valgrind/callgrind.h (Debian's valgrind)")
def test_a_real_count_orders_the_loops_as_designed():
    proc = subprocess.run([sys.executable, str(SCRIPT), "--steps", "1000", "U1"],
                          capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    row = next(line for line in proc.stdout.splitlines() if line.startswith("| U1 |"))
    naive, python, bare, core, compiled = (
        int(c.replace(",", "")) for c in [c.strip() for c in row.strip("|").split("|")][1:6])
    floor_row = next(line for line in proc.stdout.splitlines() if "floor" in line)
    floor = int(re.search(r"\| ([\d,]+) \|", floor_row).group(1).replace(",", ""))
    assert 0 < compiled < floor < core < naive
    assert floor < bare < python < naive
