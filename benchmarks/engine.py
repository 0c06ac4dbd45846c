"""The compiled engine's own measurements: its scaling table, the C limit, CLI start-up.

- :func:`scaling_table`: per-step cost of ``engine="compiled"`` runs (U2 by default) over
  D/h x p x n, as (run of K2 steps - run of K1 steps) / (K2 - K1) like the co-sim rows,
  and the bytes the controller core holds (its tables, history and scratch:
  ``CompiledController.nbytes``), the memory that grows with D/h.
- :func:`core_step_s`: the controller core alone, ``ctrl_step_many`` without recording,
  per step -- with the FMI traffic of one step measured from C (``fmu_dostep.py``) the
  limit of a closed loop in C.
- :func:`startup_s`: wall time of ``python -m orchestrator ARGS`` in a fresh process.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.loop import cosim_sampler
from benchmarks.measure import make_controller
from benchmarks.systems import Case, random_signal, random_system
from benchmarks.timing import Budget, interleaved

ROOT = Path(__file__).resolve().parents[1]
GRID_N = (2, 10, 50)
GRID_P = (3, 30)
GRID_D = (100, 1000, 10000)


def scaling_table(cases, name: str, budget: Budget) -> dict:
    """{case: (seconds per compiled step, core bytes)} for ``name`` on each case.

    Runs record x, u, u_delayed and tau but not the prediction (``record_prediction=False``,
    what a batch with summary storage needs: U2's recorded prediction is the average of p
    mode predictions, O(p) by definition). Cases with the same n are sampled interleaved.
    """
    from orchestrator.engine import compiled_twin

    out = {}
    for n in sorted({case.n for case in cases}):
        group = [case for case in cases if case.n == n]
        samplers = [cosim_sampler(name, case, budget, engine="compiled",
                                  record_prediction=False) for case in group]
        try:
            steps = interleaved(samplers, budget)
        finally:
            for sampler in samplers:
                sampler.close()
        for case, step in zip(group, steps):
            system = random_system(case)
            twin = compiled_twin(make_controller(name, case, system,
                                                 random_signal(case, (case.N + 10) * case.h)))
            out[case] = (step, twin.nbytes)
    return out


def core_step_s(name: str, case: Case, steps: int = 200_000, repeats: int = 5) -> float:
    """Median seconds per step of the controller core alone (open loop, no recording)."""
    from orchestrator.engine import compiled_twin

    system = random_system(case)
    signal = random_signal(case, (steps * (repeats + 1) + case.N + 4) * case.h)
    twin = compiled_twin(make_controller(name, case, system, signal))
    rng = np.random.default_rng(1)
    xs = rng.standard_normal((steps, case.n))
    sig = np.asarray(signal.modes_on_grid(case.h, steps * (repeats + 1)), dtype=np.int32)
    twin.reset(0.0)
    twin.step_many(xs, sig[:steps], record=False)       # warm-up
    times = []
    for r in range(1, repeats + 1):
        start = time.perf_counter_ns()
        twin.step_many(xs, sig[r * steps:(r + 1) * steps], record=False)
        times.append((time.perf_counter_ns() - start) * 1e-9 / steps)
    return statistics.median(times)


def startup_s(args: tuple[str, ...], repeats: int = 3) -> float:
    """Median wall time of ``python -m orchestrator *args`` (a fresh interpreter each)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "orchestrator", *args], cwd=ROOT,
                       capture_output=True, check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)
