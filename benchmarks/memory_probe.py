"""Build one controller of a large case in a fresh process; report time, bytes and peak RSS.

Usage: ``python benchmarks/memory_probe.py N_STATES N_INPUTS N_MODES D_OVER_H CONTROLLER``.
Prints one JSON line: ``setup_s`` (construction), ``step_s`` (median seconds per step of
the controller alone), ``table_bytes`` (the controller's own tables, when it reports
them), ``peak_rss_bytes`` (``ru_maxrss`` of this process: the high-water mark, including
construction temporaries and the interpreter). BLAS runs on one thread, as in ``run.py``.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.measure import make_controller  # noqa: E402
from benchmarks.steppers import controller_stepper  # noqa: E402
from benchmarks.systems import Case, random_signal, random_system  # noqa: E402
from benchmarks.timing import Budget, per_step  # noqa: E402

BUDGET = Budget(seconds=0.5, repeats=3, max_steps=2000)


def probe(case: Case, name: str) -> dict:
    """Construct and time controller ``name`` for ``case``; see the module docstring."""
    system = random_system(case)
    capacity = 16 + int((BUDGET.repeats + 1.5) * BUDGET.max_steps)
    signal = random_signal(case, (capacity + case.N + 4) * case.h)
    start = time.perf_counter()
    ctrl = make_controller(name, case, system, signal)
    setup = time.perf_counter() - start
    step = per_step(controller_stepper(ctrl, case, signal, capacity), BUDGET)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {"controller": name, "setup_s": setup, "step_s": step,
            "table_bytes": getattr(ctrl, "nbytes", None), "peak_rss_bytes": peak}


def main(argv: list[str]) -> int:
    """Entry point: parse the sizes and print the JSON report."""
    n, m, p, N = (int(a) for a in argv[:4])
    print(json.dumps(probe(Case(n, m, p, N), argv[4])))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
