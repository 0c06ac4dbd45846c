"""Print one table: per-step costs of swdelay against the naive baseline of the same run.

Usage::

    python benchmarks/run.py            # the full subset (a few minutes on 2 cores)
    python benchmarks/run.py --quick    # seconds: one small case of each measurement

Every ratio is naive / ours for the same case measured in this process (the naive
baseline is :mod:`benchmarks.naive`). Times are medians of repeated per-step averages
(``time.perf_counter_ns``) after a warm-up. BLAS runs on one thread, as in the batch
workers, so that the numbers do not depend on the other load of a shared machine.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import targets  # noqa: E402
from benchmarks.measure import (  # noqa: E402
    CONTROLLERS,
    Results,
    measure_alone,
    naive_sampler,
    time_naive,
)
from benchmarks.systems import Case  # noqa: E402
from benchmarks.table import render  # noqa: E402
from benchmarks.timing import Budget, interleaved  # noqa: E402

SECTIONS = ("alone", "cosim", "dostep", "engine", "startup", "batch", "memory")


@dataclass(frozen=True)
class Plan:
    """What one invocation measures, and how long it spends on each quantity."""

    alone: tuple = ()
    cosim: tuple = ()                 # (case, controllers) pairs
    dostep_steps: int = 200_000
    dostep_delays: tuple = (1000, 16382)   # D/h; 16382 = 2^14 - 2, the buffer's capacity edge
    dostep_repeats: int = 7
    batch_samples: tuple = (4, 40)   # Monte Carlo signals of the small and large batch:
    # 108 extra runs, about 3 s of work on 2 workers, against a start-up of 2-4 s
    batch_samples_compiled: tuple = (20, 80)   # the same with engine="compiled"
    batch_cpu_samples: tuple = (4, 16)        # CPU per run (benchmarks.engine), Python loop
    batch_cpu_samples_compiled: tuple = (20, 220)   # and compiled: 600 extra runs, so that
    # the per-batch start-up's own spread (about 0.5 CPU s) stays small against them
    batch_controllers: tuple = CONTROLLERS
    memory: tuple = ()                # (case, controllers) pairs
    literal: tuple = ()               # co-sim (case, controller) also timed vs the literal loop
    compiled: tuple = ()              # co-sim (case, controller) also run with engine="compiled"
    core_loop: tuple = ()             # co-sim (case, controller) also in the Python loop + C core
    scaling: tuple = ()               # cases of the compiled engine's scaling table (U2)
    folded: tuple = ()                # the same in the p-independent form (engine.FOLDED)
    core_cases: tuple = ()            # (case, controller): the controller core alone
    budget: Budget = field(default_factory=Budget)
    cosim_budget: Budget = field(default_factory=lambda: Budget(seconds=0.2, repeats=3))
    naive_budget: Budget = field(default_factory=lambda: Budget(seconds=0.2, repeats=5))


def c(n: int, p: int, N: int) -> Case:
    """Case with n states, p modes, D/h = N and max(1, n // 10) inputs."""
    return Case(n, max(1, n // 10), p, N)


FULL = Plan(
    alone=(c(2, 3, 100), c(2, 3, 1000), c(2, 3, 10000), c(2, 2, 1000), c(2, 10, 1000),
           c(2, 30, 1000), c(10, 3, 1000), c(10, 30, 1000), c(10, 3, 10000), c(50, 3, 1000)),
    cosim=((c(2, 3, 1000), CONTROLLERS), (c(2, 3, 100), CONTROLLERS),
           (c(2, 3, 10000), CONTROLLERS), (c(2, 30, 1000), ("U2",)),
           (c(10, 3, 1000), ("U2",)), (c(50, 3, 1000), ("U2",))),
    memory=((c(50, 3, 100000), CONTROLLERS),),
    literal=((c(2, 3, 1000), "U1"), (c(2, 3, 1000), "U2")),
    compiled=tuple((c(2, 3, 1000), name) for name in CONTROLLERS),
    core_loop=((c(2, 3, 1000), "U1"),),
    scaling=tuple(c(n, p, N) for N in (100, 1000, 10000) for p in (3, 30) for n in (2, 10, 50)),
    folded=tuple(c(n, p, N) for N in (1000, 10000) for p in (3, 30) for n in (2, 10, 50)),
    core_cases=tuple((c(2, 3, 1000), name) for name in CONTROLLERS),
)

QUICK = Plan(
    alone=(c(2, 3, 100),),
    cosim=((c(2, 3, 100), ("U1",)),),
    dostep_steps=20_000, dostep_repeats=3, dostep_delays=(1000,),
    batch_samples=(1, 2), batch_controllers=("U1",), batch_samples_compiled=(1, 2),
    batch_cpu_samples=(1, 2), batch_cpu_samples_compiled=(1, 3),
    compiled=((c(2, 3, 100), "U1"),), core_loop=((c(2, 3, 100), "U1"),),
    scaling=(c(2, 3, 100),), folded=(c(2, 3, 100),),
    core_cases=((c(2, 3, 100), "U1"),),
    budget=Budget(seconds=0.02, repeats=3, max_steps=2000),
    cosim_budget=Budget(seconds=0.02, repeats=3, max_steps=2000),
    naive_budget=Budget(seconds=0.02, repeats=3, max_steps=200),
)


def measure_cosim(results: Results, plan: Plan) -> None:
    """Full co-simulation steps and their naive baselines (controller + Euler plant).

    All rows are sampled in the same rounds (see :func:`benchmarks.timing.interleaved`).
    """
    from benchmarks.loop import cosim_sampler

    keys, samplers, ours, literal, compiled = [], [], [], [], []
    try:
        for case, names in plan.cosim:
            for name in names:
                keys.append(("cosim", name, case))
                ours.append(cosim_sampler(name, case, plan.budget))
                samplers += [naive_sampler(name, case, plan.naive_budget, plant=True),
                             ours[-1]]
                naive_index, ours_index = len(samplers) - 2, len(samplers) - 1
                for engine, wanted in (("compiled", plan.compiled),
                                       ("python-core", plan.core_loop)):
                    if (case, name) in wanted:
                        compiled.append((len(samplers), (engine, name, case), naive_index))
                        ours.append(cosim_sampler(name, case, plan.budget, engine=engine))
                        samplers.append(ours[-1])
                if (case, name) in plan.literal:
                    literal.append((len(samplers), ("literal", name, case), ours_index))
                    samplers.append(naive_sampler(name, case, plan.naive_budget, plant=True,
                                                  literal=True))
        values = interleaved(samplers, plan.cosim_budget)
    finally:
        for sampler in ours:
            sampler.close()
    extras = {x[0] for x in literal} | {x[0] for x in compiled}
    pairs = [v for i, v in enumerate(values) if i not in extras]
    for i, key in enumerate(keys):
        results.naive[key], results.ours[key] = pairs[2 * i], pairs[2 * i + 1]
    for sampler in ours:
        if sampler.statuses != {"ok"}:
            results.notes.append(f"co-sim: run statuses {sorted(sampler.statuses)} "
                                 "(timed steps only)")
    for index, key, ours_index in literal:
        results.naive[key], results.ours[key] = values[index], values[ours_index]
    for index, key, naive_index in compiled:       # naive of the same case, same rounds
        results.naive[key], results.ours[key] = values[naive_index], values[index]


def measure_dostep(results: Results, plan: Plan) -> None:
    """doStep from C, n = 2, h = 1e-3 repeated, for each D/h of the plan."""
    from benchmarks.fmu_dostep import time_dostep

    results.extra["dostep"] = {N: time_dostep(D=N * 1e-3, steps=plan.dostep_steps,
                                              repeats=plan.dostep_repeats)
                               for N in plan.dostep_delays}


def measure_engine(results: Results, plan: Plan) -> None:
    """The compiled engine's scaling table (U2), in the core's choice and in the folded form,
    and the controller core alone."""
    from benchmarks.engine import core_step_s, scaling_table

    results.extra["scaling"], results.extra["scaling-folded"] = scaling_table(
        plan.scaling, "U2", plan.cosim_budget, folded=plan.folded)
    quick = plan is QUICK
    results.extra["core"] = {(name, case): core_step_s(name, case,
                                                       steps=20_000 if quick else 200_000)
                             for case, name in plan.core_cases}


def measure_startup(results: Results, plan: Plan) -> None:
    """Start-up of ``swdelay --help`` and ``swdelay scenario list`` (fresh processes)."""
    from benchmarks.engine import startup_s

    results.extra["startup"] = {" ".join(a): startup_s(a) for a in
                                (("--help",), ("scenario", "list"))}


def measure_batch(results: Results, plan: Plan) -> None:
    """Monte Carlo throughput of the paper scenario on 1 and 2 worker processes."""
    from benchmarks.loop import batch_throughput

    for workers in (1, 2):
        results.extra[f"batch{workers}"] = batch_throughput(workers, plan.batch_samples,
                                                           plan.batch_controllers)
        results.extra[f"batch{workers}-compiled"] = batch_throughput(
            workers, plan.batch_samples_compiled, plan.batch_controllers, engine="compiled")
    measure_batch_cpu(results, plan)
    for name in plan.batch_controllers:
        key = ("cosim", name, targets.PAPER)
        if key not in results.naive:
            results.naive[key] = time_naive(name, targets.PAPER, plan.naive_budget, plant=True)


def measure_batch_cpu(results: Results, plan: Plan) -> None:
    """CPU seconds per Monte Carlo run, driver and 2 workers together, for each engine."""
    from benchmarks.engine import batch_cpu_per_run

    for engine, samples in (("python", plan.batch_cpu_samples),
                            ("compiled", plan.batch_cpu_samples_compiled)):
        results.extra[f"batch-cpu-{engine}"] = batch_cpu_per_run(
            samples, plan.batch_controllers, engine)


def measure_memory(results: Results, plan: Plan) -> None:
    """Each controller of the large cases, built and stepped in a fresh process."""
    from benchmarks.loop import memory_probe

    for case, names in plan.memory:
        for name in names:
            results.extra[("memory", name, case)] = memory_probe(case, name, timeout=300)


def run(plan: Plan, sections) -> Results:
    """Measure the sections of ``plan`` in order; return everything measured."""
    results = Results()
    if "alone" in sections:
        measure_alone(results, plan.alone, plan.budget, plan.naive_budget)
    steps = {"cosim": measure_cosim, "dostep": measure_dostep, "engine": measure_engine,
             "startup": measure_startup, "batch": measure_batch, "memory": measure_memory}
    for name, fn in steps.items():
        if name in sections:
            try:
                fn(results, plan)
            except (ImportError, RuntimeError, OSError) as exc:
                results.notes.append(f"{name}: not measured ({type(exc).__name__}: {exc})")
    return results


def parse_args(argv):
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="one small case per measurement (seconds; for smoke tests)")
    parser.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS),
                        help="measure only these sections")
    return parser.parse_args(argv)


def machine_note(start_load: tuple, wall: float) -> str:
    """Python, NumPy, cores, load averages at start and end, and the wall time."""
    import platform

    import numpy as np

    end_load = os.getloadavg()
    return (f"Python {platform.python_version()}, NumPy {np.__version__}, "
            f"{os.cpu_count()} cores; 1-min load average {start_load[0]:.1f} at start, "
            f"{end_load[0]:.1f} at end; wall time {wall:.0f} s.")


def main(argv=None) -> int:
    """Run the benchmarks and print the table (and notes) to stdout."""
    import time

    args = parse_args(argv)
    plan = QUICK if args.quick else FULL
    start, load = time.perf_counter(), os.getloadavg()
    results = run(plan, set(args.only))
    print(render(targets.rows(results)))
    notes = targets.header_notes() + [machine_note(load, time.perf_counter() - start)]
    for line in notes + results.notes:
        print(f"- {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
