"""The compiled engine's own measurements: its scaling table, the C limit, CLI start-up.

- :func:`scaling_table`: per-step cost of ``engine="compiled"`` runs (U2 by default) over
  D/h x p x n, in the core's choice of sums and in the folded form (:data:`FOLDED`), as
  (run of K2 steps - run of K1 steps) / (K2 - K1) like the co-sim rows but in the
  process's CPU time, and the bytes the controller core holds (its tables,
  history and scratch: ``CompiledController.nbytes``), the memory that grows with D/h.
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

from benchmarks.measure import make_controller
from benchmarks.systems import Case, random_signal, random_system
from benchmarks.timing import Budget

ROOT = Path(__file__).resolve().parents[1]
GRID_N = (2, 10, 50)
GRID_P = (3, 30)
GRID_D = (100, 1000, 10000)
#: ``direct_max`` that sums every window directly: U2's input sum is then the folded
#: c(l) = (1/p) sum_i K_i E_i^(l-1) G_i, (D/h + 1) m^2 terms per step whatever p is -- the
#: p-independent form, which the core's own choice (its cost model takes running tails
#: where they are cheaper) is meant not to exceed.
FOLDED = 10**12


def _cpu_seconds(timer, steps: int) -> float:
    """CPU time of this process for one complete compiled run of ``steps`` steps."""
    start = time.process_time_ns()
    result = timer.sim.run(timer.controller, timer.signal, timer.case.h,
                           steps * timer.case.h, engine=timer.engine,
                           record_prediction=timer.record_prediction)
    timer.statuses.add(result.status)
    return (time.process_time_ns() - start) * 1e-9


def scaling_table(cases, name: str, budget: Budget, folded=()) -> tuple[dict, dict]:
    """{case: (seconds per compiled step, core bytes, form of the input sum)} for ``name``
    on each case, in the core's own choice of sums and, for the cases of ``folded``, in the
    folded form (the form: :func:`input_sum_label`).

    Runs record x, u, u_delayed and tau but not the prediction (``record_prediction=False``,
    what a batch with summary storage needs: U2's recorded prediction is the average of p
    mode predictions, O(p) by definition). A step is (run of K2 steps - run of K1 steps)
    / (K2 - K1), K1 = D/h + 500, K2 - K1 >= 20 000 calibrated to about ``budget.seconds``,
    median over ``budget.repeats`` pairs, in **CPU time of the process**
    (``time.process_time_ns``): the whole run is one single-threaded C call, so the CPU time
    is the step's own cost, while the wall time of sub-microsecond steps on a shared
    machine measures the other processes' load. The runs with the same n, in both forms,
    are sampled in turn, round after round, so that the ratios between them come from the
    same stretch of time.

    Returns
    -------
    tuple of dict
        The core's choice (``direct_max`` by default), and the folded form
        (``direct_max`` = :data:`FOLDED`).
    """
    from benchmarks.loop import CosimTimer

    runs = [(case, None) for case in cases] + [(case, FOLDED) for case in folded]
    out = {}
    for n in sorted({case.n for case, _ in runs}):
        group = [run for run in runs if run[0].n == n]
        timers, spans = [], []
        try:
            for case, direct_max in group:
                k1 = case.N + 500
                probe = CosimTimer(case, name, 4 * k1, "compiled", record_prediction=False,
                                   direct_max=direct_max)
                per = max((_cpu_seconds(probe, 4 * k1) - _cpu_seconds(probe, k1)) / (3 * k1),
                          1e-8)
                probe.close()
                extra = max(20_000, int(budget.seconds / per))
                timers.append(CosimTimer(case, name, k1 + extra, "compiled",
                                         record_prediction=False, direct_max=direct_max))
                spans.append((k1, extra))
            samples = [[] for _ in group]
            for _ in range(max(3, budget.repeats)):
                for i, (timer, (k1, extra)) in enumerate(zip(timers, spans)):
                    short = _cpu_seconds(timer, k1)
                    samples[i].append((_cpu_seconds(timer, k1 + extra) - short) / extra)
        finally:
            for timer in timers:
                timer.close()
        for run, timer, values in zip(group, timers, samples):
            out[run] = (statistics.median(values), timer.controller.nbytes,
                        input_sum_label(timer.controller))
    return ({case: v for (case, dm), v in out.items() if dm is None},
            {case: v for (case, dm), v in out.items() if dm is not None})


def input_sum_label(controller) -> str:
    """The form of U2's input sum the core took, e.g. ``fft 64+1024`` or ``running``."""
    form, blocks = controller.input_sum
    return form + (" " + "+".join(map(str, blocks)) if blocks else "")


def core_step_s(name: str, case: Case, steps: int = 200_000, repeats: int = 5) -> float:
    """Median CPU seconds per step of the controller core alone (open loop, no recording)."""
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
        start = time.process_time_ns()      # CPU time: the call is single-threaded C
        twin.step_many(xs, sig[r * steps:(r + 1) * steps], record=False)
        times.append((time.process_time_ns() - start) * 1e-9 / steps)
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


def batch_cpu_per_run(samples: tuple, controllers, engine: str, workers: int = 2,
                      seed: int = 11) -> float:
    """CPU seconds per run of a paper Monte Carlo, driver and workers together.

    Two batches (``samples`` = (small, large) signals, each run with every controller, T =
    10, summary storage, ``processes`` executor with ``workers`` workers) in a child
    process each; the child's own and its exited workers' CPU time
    (``RUSAGE_SELF + RUSAGE_CHILDREN``) of the larger minus the smaller, per extra run.
    ``workers / cpu_per_run`` is then the rate the batch reaches on idle cores -- what
    a shared machine's wall clock cannot show.
    """
    cpu = []
    for size in samples:
        proc = subprocess.run([sys.executable, "-c", _BATCH_CPU, engine, str(size),
                               str(workers), str(seed), ",".join(controllers)], cwd=ROOT,
                              capture_output=True, text=True, check=True)
        cpu.append(float(proc.stdout.strip().splitlines()[-1]))
    runs = [s * len(controllers) for s in samples]
    return (cpu[1] - cpu[0]) / (runs[1] - runs[0])


_BATCH_CPU = """
import resource, sys, tempfile
from orchestrator.batch import montecarlo_specs, run_batch

def main():
    engine, size, workers, seed, names = sys.argv[1:6]
    specs = montecarlo_specs("paper", int(size), controllers=tuple(names.split(",")),
                             seed=int(seed), engine=engine)
    with tempfile.TemporaryDirectory() as tmp:
        report = run_batch(specs, executor="processes", workers=int(workers), out_dir=tmp,
                           store="summary")
    assert set(report.statuses) == {"ok"}, report.statuses
    cpu = sum(getattr(resource.getrusage(who), f) for who in
              (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN) for f in ("ru_utime", "ru_stime"))
    print(cpu)

if __name__ == "__main__":
    main()
"""
