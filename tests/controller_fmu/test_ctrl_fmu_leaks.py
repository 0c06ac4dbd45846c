"""Zero leaks over 1000 cycles of the controller FMU (valgrind memcheck; ASan + UBSan where
it works), with the approach of tests/fmu/leak_check.py: a C harness linked with the FMU's
own sources/ (config.h included), memory through counting FMI callbacks, every
allocation failed in turn."""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from support.systems import random_system

from fmus.controller.fmu import C_SOURCES, controller_fmu

HARNESS = Path(__file__).resolve().parent / "leak_harness.c"
WARN = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]


def _sources(tmp: Path) -> Path:
    system = random_system()
    path = controller_fmu(system.python("U2").describe(), system.u_history)
    with zipfile.ZipFile(path) as zf:
        for name in zf.namelist():
            if name.startswith("sources/"):
                zf.extract(name, tmp)
    return tmp / "sources"


def _compile(src: Path, out: Path, extra: list[str]) -> Path:
    cmd = ["gcc", *WARN, "-g", *extra, f"-I{src}", str(HARNESS),
           *(str(src / c) for c in C_SOURCES), "-o", str(out), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


@pytest.mark.slow
@pytest.mark.timeout(900, method="thread")
def test_no_leaks_under_valgrind(tmp_path):
    if shutil.which("valgrind") is None or shutil.which("gcc") is None:
        pytest.skip("valgrind or gcc is not installed")
    exe = _compile(_sources(tmp_path), tmp_path / "harness", ["-O1"])
    proc = subprocess.run(["valgrind", "--leak-check=full",
                           "--show-leak-kinds=definite,indirect",
                           "--errors-for-leak-kinds=definite,indirect", "--error-exitcode=99",
                           "-q", str(exe), "1000"], capture_output=True, text=True, timeout=880)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "controller cycles 1000" in out and "failures 0" in out, out


@pytest.mark.slow
@pytest.mark.timeout(600, method="thread")
def test_no_leaks_or_memory_errors_under_asan(tmp_path):
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    try:
        exe = _compile(_sources(tmp_path), tmp_path / "harness_asan",
                       ["-O1", "-fsanitize=address,undefined", "-fno-omit-frame-pointer",
                        "-fno-sanitize-recover=all"])
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"gcc cannot build with ASan here: {exc.stderr[-300:]}")
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
    proc = subprocess.run([str(exe), "1000"], capture_output=True, text=True, env=env,
                          timeout=580)
    out = proc.stdout + proc.stderr
    if ("LeakSanitizer does not work under ptrace" in out
            or "LeakSanitizer has encountered a fatal error" in out):
        pytest.skip("LeakSanitizer cannot run in this sandbox: " + out[-300:])
    assert proc.returncode == 0, out
    assert "controller cycles 1000" in out and "failures 0" in out, out
