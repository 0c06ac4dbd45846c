"""Full co-simulation steps, batch throughput and the memory probe.

A co-simulation step (FMU doStep + controller + recording) is timed as the difference of
two complete :meth:`orchestrator.cosim.CoSimulation.run` calls of K1 and K2 steps,
divided by K2 - K1 (the median over repeats of that difference). Everything a run does once (reset,
start values, building the result) cancels; everything it does per step, including
filling the result arrays and the DataFrame, stays.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from benchmarks.measure import make_controller
from benchmarks.systems import Case, random_signal, random_system
from benchmarks.timing import Budget, Sampler, interleaved

HERE = Path(__file__).resolve().parent
#: Safety margin of the divergence guard: the benchmark times steps, not stability.
MAX_STATE_NORM = 1e200


def build_fmu(case: Case, system):
    """The plant FMU of ``case`` (exact integrator, D = N h), from the builder's cache."""
    from fmus.build import build_plant_fmu
    from fmus.spec import PlantSpec

    spec = PlantSpec(system.A, system.B, case.delay, x0=[1.0] * case.n,
                     max_state_norm=MAX_STATE_NORM)
    return build_plant_fmu(case.n, case.m, case.p, spec=spec)


class CosimTimer:
    """Runs of one case and controller, reusing one FMU instance and one controller.

    ``direct_max`` (compiled engines only) is passed to the C twin: None for the core's own
    choice of direct and running window sums, :data:`benchmarks.engine.FOLDED` for every
    sum direct.
    """

    def __init__(self, case: Case, name: str, horizon_steps: int, engine: str = "python",
                 record_prediction: bool = True, direct_max: int | None = None):
        from orchestrator.cosim import CoSimulation

        self.case, self.engine, self.record_prediction = case, engine, record_prediction
        system = random_system(case)
        self.signal = random_signal(case, (horizon_steps + case.N + 4) * case.h)
        self.controller = make_controller(name, case, system, self.signal)
        if engine != "python":          # the C twin built once, not at every run
            from orchestrator.engine import compiled_twin

            options = {} if direct_max is None else {"direct_max": direct_max}
            self.controller = compiled_twin(self.controller, **options)
        if engine == "python-core":     # the Python loop stepping the C core through ctypes
            self.engine = "python"
        self.sim = CoSimulation(build_fmu(case, system))
        self.statuses: set[str] = set()

    def seconds(self, steps: int) -> float:
        """Wall time of one complete run of ``steps`` steps."""
        start = time.perf_counter_ns()
        result = self.sim.run(self.controller, self.signal, self.case.h, steps * self.case.h,
                              engine=self.engine, record_prediction=self.record_prediction)
        elapsed = (time.perf_counter_ns() - start) * 1e-9
        self.statuses.add(result.status)
        return elapsed

    def close(self) -> None:
        """Free the FMU instance."""
        self.sim.close()


@dataclass
class CosimSampler(Sampler):
    """A :class:`Sampler` of co-simulation runs, with their statuses and the FMU's close."""

    statuses: set = field(default_factory=set)
    close: object = None


def cosim_sampler(name: str, case: Case, budget: Budget, engine: str = "python",
                  record_prediction: bool = True) -> CosimSampler:
    """Sampler of the full co-simulation step: one run of K1 and one of K2 steps per sample.

    K1 = N + 500 steps (every step after the first N sees a full delay window) and
    K2 = K1 + S with S >= K1 + 1000 calibrated so that the long run takes about
    ``budget.seconds``; ``engine`` is passed to :meth:`CoSimulation.run` (``"python-core"``:
    the Python loop with the controller's C twin, :class:`fmus.controller.CompiledController`,
    called once per step through ctypes). A sample is
    (t(K2) - t(K1)) / S; statuses other than ``"ok"`` are
    collected in the sampler's ``statuses``.
    """
    k1 = case.N + 500
    probe = CosimTimer(case, name, 4 * k1, engine, record_prediction)
    first = probe.seconds(k1)
    # per step from the difference of two lengths (a run's fixed cost, milliseconds, would
    # otherwise dominate the estimate for the compiled engine's sub-microsecond steps)
    per = (probe.seconds(4 * k1) - probe.seconds(k1)) / (3 * k1)
    probe.close()
    extra = max(k1 + 1000, int(budget.seconds / max(per, first / k1 / 1000, 1e-8)))
    timer = CosimTimer(case, name, k1 + extra, engine, record_prediction)
    timer.statuses |= probe.statuses

    def sample() -> float:
        short = timer.seconds(k1)
        return max(timer.seconds(k1 + extra) - short, 0.0) / extra

    return CosimSampler(sample, statuses=timer.statuses, close=timer.close)


def time_cosim(name: str, case: Case, budget: Budget) -> tuple[float, set]:
    """Median seconds per co-simulation step of ``name`` alone, and the run statuses."""
    sampler = cosim_sampler(name, case, budget)
    try:
        return interleaved([sampler], budget)[0], sampler.statuses
    finally:
        sampler.close()


def batch_seconds(workers: int, samples: int, controllers, seed: int = 7,
                  engine: str = "python") -> float:
    """Wall seconds of a Monte Carlo batch of the paper scenario (T = 10, h = 1e-3).

    ``samples`` random dwell-admissible signals, each run with every controller in
    ``controllers``, on ``workers`` long-lived worker processes (``processes`` executor,
    worker start-up included), into a fresh directory, summary storage, with the loop
    ``engine``. Raises if a run failed.
    """
    from orchestrator.batch import montecarlo_specs, run_batch

    specs = montecarlo_specs("paper", samples, controllers=tuple(controllers), seed=seed,
                             engine=engine)
    with tempfile.TemporaryDirectory(prefix="swdelay-bench-batch-") as tmp:
        report = run_batch(specs, executor="processes", workers=workers, out_dir=tmp)
    bad = {k: v for k, v in report.statuses.items() if k != "ok"}
    if bad:
        raise RuntimeError(f"batch runs failed: {bad}")
    return report.wall_s


@dataclass(frozen=True)
class Throughput:
    """Runs per second of the paper Monte Carlo on some workers.

    Attributes
    ----------
    batch : float
        Runs / wall time of the larger batch, worker start-up included.
    steady : float or None
        (runs of the larger batch - runs of the smaller) / (difference of wall times):
        the rate once the workers are up, what a batch of thousands of runs sees (None
        when noise made the larger batch no slower than the smaller one).
    runs : tuple of int
        Runs in the smaller and the larger batch.
    """

    batch: float
    steady: float
    runs: tuple


def batch_throughput(workers: int, samples: tuple, controllers,
                     engine: str = "python") -> Throughput:
    """Throughput of two batch sizes (``samples`` = (small, large)) on ``workers``."""
    runs = tuple(s * len(controllers) for s in samples)
    small, large = (batch_seconds(workers, s, controllers, engine=engine) for s in samples)
    steady = (runs[1] - runs[0]) / (large - small) if large > small else None
    return Throughput(runs[1] / large, steady, runs)


def memory_probe(case: Case, name: str, timeout: float) -> dict:
    """Run :mod:`benchmarks.memory_probe` for one controller in a fresh process.

    Returns its JSON report, or ``{"error": text}`` if it failed or timed out.
    """
    cmd = [sys.executable, str(HERE / "memory_probe.py"), str(case.n), str(case.m),
           str(case.p), str(case.N), name]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                              check=False)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout:g} s"}
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines()
        return {"error": lines[-1] if lines else f"exit code {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])
