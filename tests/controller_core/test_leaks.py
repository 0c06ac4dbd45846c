"""No leak and no memory error over many create/step/serialize/restore/free cycles.

tests/controller_core/leak_harness.c is linked with the core's sources (and the plant's
expm, from the one path in ``fmus/controller/build.py``) and run under valgrind memcheck
(definite and indirect leaks and every memory error are failures) and, where the
sandbox allows it, under ASan + UBSan. Memory comes from counting allocator callbacks
(as FMI's allocateMemory/freeMemory), every allocation of ctrl_create fails in turn once
(CTRL_ERR_MEMORY, nothing leaked), and the block counts must balance.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from fmus.controller import build

HARNESS = Path(__file__).resolve().parent / "leak_harness.c"


def _compile(tmp: Path, extra: list[str]) -> Path:
    exe = tmp / ("harness" + "".join(e.split("=")[0] for e in extra if e.startswith("-f")))
    cc = os.environ.get("CC", "gcc")
    cmd = [cc, *(f for f in build.CFLAGS if f != "-fPIC"), "-g", *extra,
           f"-I{build.CORE_DIR}", f"-I{build.EXPM_SOURCE.parent}",
           str(HARNESS),
           *(str(build.CORE_DIR / c) for c in build.C_SOURCES), str(build.EXPM_SOURCE),
           "-o", str(exe), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


@pytest.mark.slow
@pytest.mark.timeout(600, method="thread")
def test_no_leaks_under_valgrind(tmp_path):
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed")
    exe = _compile(tmp_path, ["-O1"])
    proc = subprocess.run(["valgrind", "--leak-check=full",
                           "--show-leak-kinds=definite,indirect",
                           "--errors-for-leak-kinds=definite,indirect", "--error-exitcode=99",
                           str(exe), "200"], capture_output=True, text=True, timeout=580)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert re.search(r"cycles 200 allocs (\d+) frees \1 failures 0", out), out
    assert "ERROR SUMMARY: 0 errors" in out, out
    assert "All heap blocks were freed" in out, out


@pytest.mark.slow
@pytest.mark.timeout(300, method="thread")
def test_no_memory_errors_under_asan(tmp_path):
    try:
        exe = _compile(tmp_path, ["-O1", "-fsanitize=address,undefined",
                                  "-fno-sanitize-recover=all"])
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"ASan build not available: {exc.stderr[-300:]}")
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1"}
    proc = subprocess.run([str(exe), "50"], capture_output=True, text=True, timeout=280, env=env)
    out = proc.stdout + proc.stderr
    if proc.returncode != 0 and "LeakSanitizer does not work" in out:
        pytest.skip("LeakSanitizer cannot run in this sandbox")
    assert proc.returncode == 0, out
    assert re.search(r"cycles 50 allocs (\d+) frees \1 failures 0", out), out
