"""Build the leak harnesses with the plant sources (FMI 2 and FMI 3 glue) and run them.

``leak_harness.c`` drives the FMI 2 glue (and counts every block through the FMI 2
memory callbacks, failing each allocation in turn); ``leak_harness3.c`` drives the FMI 3
glue, which allocates with calloc/free, so its leaks are found by valgrind and ASan.

Usage (from the repository root)::

    python3 tests/fmu/leak_check.py [--tool valgrind|asan|all] [--cycles 1000]

``valgrind`` runs memcheck with ``--leak-check=full --errors-for-leak-kinds=definite,indirect
--error-exitcode=99``; ``asan`` builds with ``-fsanitize=address,undefined`` and
``detect_leaks=1``. Exit code 0 when every selected tool reports no leak and no error;
77 when no selected tool is available.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HARNESSES = {2: Path(__file__).resolve().parent / "leak_harness.c",
             3: Path(__file__).resolve().parent / "leak_harness3.c"}
SKIP = 77
WARN = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]


def write_tree(dest: Path, fmi_version: int) -> Path:
    """Write the FMU's flat source tree for a 2x1x3 plant into ``dest``."""
    sys.path.insert(0, str(ROOT))
    from fmus import build, spec

    s = spec.PlantSpec.default(2, 1, 3)
    build.write_sources(s, build.guid_for(s, fmi_version=fmi_version), dest, fmi_version)
    return dest


def compile_harness(src: Path, out: Path, extra: list[str], fmi_version: int) -> None:
    from fmus import build

    sources = [str(src / c) for c in build.c_sources(fmi_version)]
    cmd = ["gcc", *WARN, "-g", *extra, f"-I{src}", str(HARNESSES[fmi_version]), *sources,
           "-o", str(out), "-lm"]
    subprocess.run(cmd, check=True)


def asan_works(tmp: Path) -> bool:
    """ASan with leak detection needs ptrace-like access that some sandboxes forbid."""
    probe = tmp / "probe.c"
    probe.write_text("#include <stdlib.h>\nint main(void){void *p=malloc(8);free(p);return 0;}\n")
    try:
        subprocess.run(["gcc", "-fsanitize=address,undefined", str(probe), "-o",
                        str(tmp / "probe")], check=True, capture_output=True)
        r = subprocess.run([str(tmp / "probe")], capture_output=True,
                           env={**os.environ, "ASAN_OPTIONS": "detect_leaks=1"}, timeout=60)
    except (subprocess.CalledProcessError, OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def available(tool: str, tmp: Path) -> bool:
    if shutil.which("gcc") is None:
        return False
    if tool == "valgrind":
        return shutil.which("valgrind") is not None
    return asan_works(tmp)


def run_valgrind(src: Path, tmp: Path, cycles: int, fmi_version: int) -> int:
    exe = tmp / f"harness{fmi_version}_valgrind"
    compile_harness(src, exe, ["-O1"], fmi_version)
    cmd = ["valgrind", "--leak-check=full", "--show-leak-kinds=definite,indirect",
           "--errors-for-leak-kinds=definite,indirect", "--error-exitcode=99", "-q",
           str(exe), str(cycles)]
    print("+", " ".join(cmd), flush=True)
    return subprocess.run(cmd).returncode


def run_asan(src: Path, tmp: Path, cycles: int, fmi_version: int) -> int:
    exe = tmp / f"harness{fmi_version}_asan"
    compile_harness(src, exe, ["-O1", "-fsanitize=address,undefined",
                               "-fno-omit-frame-pointer", "-fno-sanitize-recover=all"],
                    fmi_version)
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
    print("+", exe, cycles, "(ASan + UBSan)", flush=True)
    return subprocess.run([str(exe), str(cycles)], env=env).returncode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tool", choices=("valgrind", "asan", "all"), default="all")
    parser.add_argument("--cycles", type=int, default=1000)
    args = parser.parse_args(argv)
    tools = ("valgrind", "asan") if args.tool == "all" else (args.tool,)
    with tempfile.TemporaryDirectory(prefix="swdelay-leaks-") as tmp_name:
        tmp = Path(tmp_name)
        ran, worst = 0, 0
        for tool in tools:
            if not available(tool, tmp):
                print(f"{tool}: not available, skipped", flush=True)
                continue
            for version in (2, 3):
                src = write_tree(tmp / f"sources{version}", version)
                rc = (run_valgrind if tool == "valgrind" else run_asan)(src, tmp, args.cycles,
                                                                        version)
                print(f"{tool} FMI {version}: exit code {rc}", flush=True)
                worst = worst or rc
            ran += 1
        return worst if ran else SKIP


if __name__ == "__main__":
    sys.exit(main())
