"""Instructions per step, counted by valgrind: the per-step costs without the machine's noise.

Usage: ``python benchmarks/instructions.py [--steps K] [U1 U2 exact]`` (paper sizes n = 2,
m = 1, p = 3, D/h = 1000; needs ``valgrind`` and its ``valgrind/callgrind.h``).

A shared machine's wall clock and even its CPU time move by up to 2x within minutes
(``benchmarks/README.md``), so two versions of the code timed one after the other cannot
tell a 10 % change from the noise. Instructions executed are repeatable: the same code,
inputs and environment give the same count whatever else the machine does. This script
runs one child Python process under ``valgrind --tool=callgrind`` with collection off; the
child switches it on only around the runs it measures (callgrind's client requests, from a
three-function helper compiled here) and dumps a count after each. For each quantity

    instructions per step = (count of a run of 2 K steps - count of a run of K steps) / K,

so everything a run does once (reset, start values, building the result) cancels. It
prints, in one table, the Python loop's full co-simulation step for each controller (with
the prediction recorded, as ``benchmarks/run.py`` times it, and without, as a ``summary``
batch runs it), the same loop with the controller's C core called through ctypes (no
prediction recorded: what any Python-stepped loop costs with the controller's arithmetic
out of Python), the loop's floor (a do-nothing controller), the compiled engine's step,
and the naive published algorithm's (with its Euler plant step), with the ratios of the
same run. It is an instruction count, not a time: a NumPy call and a cache miss are an
instruction each, so compare versions of the code with it, and read times in
``benchmarks/run.py``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.systems import Case  # noqa: E402

CASE = Case(2, 1, 3, 1000)
#: Steps K of the shorter run (the longer one has 2 K; K >= D/h, so that both runs' last K
#: steps see a full window); the naive baseline, already in its steady state, runs K / 10.
STEPS = 2000

_HELPER = r"""
#include <valgrind/callgrind.h>
void swd_cg_on(void) { CALLGRIND_ZERO_STATS; CALLGRIND_TOGGLE_COLLECT; }
void swd_cg_off(void) { CALLGRIND_TOGGLE_COLLECT; }
void swd_cg_dump(const char *label) { CALLGRIND_DUMP_STATS_AT(label); }
"""


def _helper(tmp: Path):
    """The compiled client requests (ctypes functions on, off, dump)."""
    import ctypes

    src, lib = tmp / "cg.c", tmp / "cg.so"
    src.write_text(_HELPER)
    cc = sysconfig.get_config_var("CC") or "cc"
    subprocess.run([cc.split()[0], "-O1", "-shared", "-fPIC", str(src), "-o", str(lib)],
                   check=True)
    h = ctypes.CDLL(str(lib))
    h.swd_cg_dump.argtypes = [ctypes.c_char_p]
    return h.swd_cg_on, h.swd_cg_off, h.swd_cg_dump


def _measured(name: str, steps: int):
    """(label, run(count)) pairs the child measures for controller ``name``."""
    from benchmarks.loop import CosimTimer
    from benchmarks.steppers import naive_stepper
    from benchmarks.systems import random_system

    horizon = 2 * steps + 10
    python = CosimTimer(CASE, name, horizon)
    summary = CosimTimer(CASE, name, horizon, record_prediction=False)
    core = CosimTimer(CASE, name, horizon, engine="python-core", record_prediction=False)
    compiled = CosimTimer(CASE, name, horizon, engine="compiled", record_prediction=False)
    naive = naive_stepper(CASE, random_system(CASE), name, plant=True)
    return [(f"{name} python", python.seconds, steps),
            (f"{name} python, no prediction", summary.seconds, steps),
            (f"{name} python, C core", core.seconds, steps),
            (f"{name} compiled", compiled.seconds, steps),
            (f"{name} naive", naive, max(10, steps // 10))]


def _floor(steps: int):
    from benchmarks.loop import CosimTimer
    from benchmarks.loop_floor import Constant

    timer = CosimTimer(CASE, "U1", 2 * steps + 10)
    timer.controller = Constant()
    return [("floor python", timer.seconds, steps)]


def child(names: list[str], steps: int, tmp: Path) -> None:
    """Inside valgrind: measure each quantity with collection on only around its runs."""
    on, off, dump = _helper(tmp)
    todo = [item for name in names for item in _measured(name, steps)] + _floor(steps)
    for label, run, k in todo:
        run(k)                                    # warm-up: tables, caches, first calls
        for count in (k, 2 * k):
            on()
            run(count)
            off()
            dump(f"{label}|{count}".encode())


def _totals(out_dir: Path) -> dict[str, dict[int, int]]:
    """{label: {steps: instructions}} from the dump files of the child."""
    found: dict[str, dict[int, int]] = {}
    for path in sorted(out_dir.glob("cg.out*")):
        label, total = None, None
        for line in path.read_text(errors="replace").splitlines():
            if line.startswith("desc: Trigger: Client Request: "):
                label = line.split("Client Request: ", 1)[1].strip()
            elif line.startswith(("totals:", "summary:")):
                total = int(line.split()[1])
        if label and "|" in label and total is not None:
            what, count = label.rsplit("|", 1)
            found.setdefault(what, {})[int(count)] = total
    return found


def per_step(counts: dict[int, int]) -> float:
    """(count(2 K) - count(K)) / K from the two runs of one quantity."""
    (k1, i1), (k2, i2) = sorted(counts.items())
    return (i2 - i1) / (k2 - k1)


def main(argv: list[str]) -> int:
    """Run the child under callgrind and print instructions per step with ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("controllers", nargs="*", default=["U1", "U2", "exact"])
    parser.add_argument("--steps", type=int, default=STEPS, help="K (default %(default)s)")
    parser.add_argument("--child", metavar="DIR", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    bad = [c for c in args.controllers if c not in ("U1", "U2", "exact")]
    if bad:
        parser.error(f"controllers are U1, U2 and exact, not {', '.join(bad)}")
    if args.steps < CASE.N:
        # below D/h the K steps of the difference would include the start-up transient
        parser.error(f"--steps {args.steps}: at least D/h = {CASE.N}, so that the steps "
                     "measured see a full window")
    if args.child:
        child(args.controllers, args.steps, Path(args.child))
        return 0
    if shutil.which("valgrind") is None:
        print("benchmarks/instructions.py: valgrind not found (apt-get install valgrind)",
              file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="swdelay-cg-") as tmp:
        cmd = ["valgrind", "--tool=callgrind", "--collect-atstart=no",
               f"--callgrind-out-file={tmp}/cg.out", f"--log-file={tmp}/valgrind.log",
               sys.executable, str(Path(__file__)),
               "--child", tmp, "--steps", str(args.steps), *args.controllers]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            # the child's own error (valgrind's messages go to its log file)
            tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            print(f"benchmarks/instructions.py: the child failed under valgrind "
                  f"(exit {proc.returncode}): {tail}", file=sys.stderr)
            return 1
        found = _totals(Path(tmp))
    ir = {label: per_step(counts) for label, counts in found.items() if len(counts) == 2}
    print(f"instructions per step, n={CASE.n} m={CASE.m} p={CASE.p} D/h={CASE.N} "
          f"(valgrind, K = {args.steps})")
    print("| controller | naive | Python loop | no prediction | Python loop + C core | "
          "compiled | naive/Python | Python/compiled |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.controllers:
        naive, py = ir[f"{name} naive"], ir[f"{name} python"]
        bare, comp = ir[f"{name} python, no prediction"], ir[f"{name} compiled"]
        core = ir[f"{name} python, C core"]
        print(f"| {name} | {naive:,.0f} | {py:,.0f} | {bare:,.0f} | {core:,.0f} | "
              f"{comp:,.0f} | {naive / py:.1f}x | {py / comp:.1f}x |")
    print(f"| (do-nothing controller: the Python loop's floor) | | {ir['floor python']:,.0f} "
          "| | | | | |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
