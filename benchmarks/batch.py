"""Batch machinery throughput: driver overhead, resume, summarize, a real Monte Carlo.

Prints, never asserts (timings on a shared machine vary; compare the ratios of one run):

1. driver overhead with a no-op runner (a precomputed 3-row result per run, no FMU, no
   pandas: what is left is the batch machinery itself): runs/s on
   ``serial`` (the baseline: everything in the driver process), ``processes`` and Dask
   (LocalCluster), 2 workers each;
2. a no-op resume of N completed records (N = 100,000 by default): the wall time of
   ``run_batch`` when every run is already complete;
3. ``summarize`` on those N records: wall time and peak RSS (its own ``VmHWM``, in a child
   process), next to the peak RSS of its imports alone;
4. a Monte Carlo of the paper scenario (T = 10, 2 workers, summary storage): runs/s and
   the time per co-simulation step it implies (wall x workers / (runs x steps)).

Usage::

    OPENBLAS_NUM_THREADS=1 python3 benchmarks/batch.py [--records 100000] [--noop 20000]
        [--mc 10] [--skip-mc]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.batch import (  # noqa: E402
    RunSpec,
    Task,
    digest_of,
    montecarlo_specs,
    run_batch,
)

CONTENT = {"noop": "scenario"}
CONTENT_SHA = digest_of(CONTENT)
FMU = "0" * 64


class NoopRunner:
    """Prepares tasks like the real runner (content, identities, run id); runs nothing."""

    info = {"controller": "U1", "use_dwell_time": True, "cost_method": "trapezoid"}

    def prepare(self, spec: RunSpec) -> Task:
        return Task.make(spec, CONTENT, FMU, self.info, CONTENT_SHA)  # info shared, as the
        # real runner shares it per (scenario, overrides)

    def __call__(self, task: Task) -> NoopResult:
        return NoopResult()


class NoopResult:
    """The part of :class:`~orchestrator.results.SimulationResult` a record reads."""

    status, message, attrs = "ok", "", {"h": 0.5}
    time = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    x = np.column_stack([0.5 ** np.arange(5.0), -(0.5 ** np.arange(5.0))])
    df = range(5)

    def cost(self, method: str = "exact") -> float:
        return float(np.sum(self.x ** 2))


def _specs(n: int) -> list[RunSpec]:
    return montecarlo_specs("noop", n, controllers=("U1",), seed=1)


def driver_overhead(n: int, tmp: Path) -> dict:
    """Runs/s of each executor, whole batch and marginal (n vs n/5 runs: start-up removed)."""
    out = {}
    for executor in ("serial", "processes", "dask"):
        walls = {}
        for size in (n // 5, n):
            report = run_batch(_specs(size), executor=executor, workers=2, runner=NoopRunner(),
                               out_dir=tmp / f"noop-{executor}-{size}")
            assert report.statuses == {"ok": size}, report.statuses
            walls[size] = report.wall_s
        marginal = (n - n // 5) / max(walls[n] - walls[n // 5], 1e-9)
        out[executor] = marginal
        print(f"  {executor:9s} {n} no-op runs in {walls[n]:.2f} s = {n / walls[n]:7.0f} "
              f"runs/s including start-up; marginal {marginal:7.0f} runs/s", flush=True)
    return out


def fill_store(n: int, out: Path) -> None:
    """Commit n completed no-op records (as a finished batch would have left them)."""
    report = run_batch(_specs(n), executor="serial", runner=NoopRunner(), out_dir=out)
    assert report.executed == n


def resume(n: int, out: Path) -> float:
    start = time.perf_counter()
    report = run_batch(_specs(n), executor="processes", workers=2, runner=NoopRunner(),
                       out_dir=out)
    wall = time.perf_counter() - start
    assert (report.executed, report.skipped) == (0, n), report.line()
    return wall


SUMMARIZE = """
import json, sys, time
t = time.perf_counter()
from orchestrator.analysis import summarize
if sys.argv[2] == "baseline":      # the imports and one empty figure saved, no records
    from matplotlib.figure import Figure
    Figure().savefig(sys.argv[1] + "/empty.png")
    runs = 0
else:
    runs = len(summarize(sys.argv[1]).runs)
hwm = [line for line in open("/proc/self/status") if line.startswith("VmHWM:")][0]
print(json.dumps({"wall": time.perf_counter() - t, "runs": runs,
                  "rss_mb": int(hwm.split()[1]) / 1024}))
"""


def summarize_child(out: Path, what: str = "summarize") -> dict:
    """Wall time and peak RSS of ``summarize(out)`` in a fresh interpreter; with
    ``what="baseline"`` of its imports alone (plus drawing one empty figure).

    The peak is the child's ``VmHWM`` (high-water mark of its own memory map), not
    ``getrusage().ru_maxrss``: Linux carries ``ru_maxrss`` across fork and exec, so a
    child of this (large) benchmark process would report at least the parent's RSS.
    """
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run([sys.executable, "-c", SUMMARIZE, str(out), what], env=env,
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def load_average() -> str:
    """The 1, 5 and 15 minute load averages (the machine is shared: read timings with it)."""
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def paper_montecarlo(n: int, tmp: Path) -> None:
    specs = montecarlo_specs("paper", n, controllers=("U1", "U2", "exact"), seed=1)
    report = run_batch(specs, executor="processes", workers=2, out_dir=tmp / "mc",
                       store="summary")
    steps = 10_000
    step_us = report.wall_s * 2 / (report.executed * steps) * 1e6
    print(f"  paper Monte Carlo, T = 10, 2 workers, summary storage: {report.executed} runs "
          f"in {report.wall_s:.1f} s = {report.throughput:.2f} runs/s; implied "
          f"{step_us:.1f} us per step per worker ({report.statuses})", flush=True)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noop", type=int, default=20_000, help="no-op runs per executor")
    parser.add_argument("--records", type=int, default=100_000,
                        help="records for the resume and summarize measurements")
    parser.add_argument("--mc", type=int, default=10, help="paper Monte Carlo samples")
    parser.add_argument("--skip-mc", action="store_true")
    args = parser.parse_args(argv)
    print(f"load average at start (1, 5, 15 min): {load_average()} on {os.cpu_count()} "
          "CPUs", flush=True)
    with tempfile.TemporaryDirectory(prefix="swdelay-bench-") as tmp:
        tmp = Path(tmp)
        print("1. driver overhead (no-op runner, 2 workers):", flush=True)
        rates = driver_overhead(args.noop, tmp)
        print(f"  marginal ratios to serial: processes {rates['processes'] / rates['serial']:.2f}, "
              f"dask {rates['dask'] / rates['serial']:.2f}", flush=True)
        big = tmp / "big"
        t = time.perf_counter()
        fill_store(args.records, big)
        fill = time.perf_counter() - t
        print(f"2. committing {args.records} records (serial no-op batch): {fill:.1f} s = "
              f"{args.records / fill:.0f} runs/s", flush=True)
        wall = resume(args.records, big)
        print(f"   no-op resume of {args.records} completed records: {wall:.2f} s", flush=True)
        res = summarize_child(big)
        size = sum(p.stat().st_size for p in big.rglob("*") if p.is_file())
        with tempfile.TemporaryDirectory(prefix="swdelay-bench-") as empty:
            base = summarize_child(Path(empty), "baseline")
        print(f"3. summarize on {res['runs']} records: {res['wall']:.2f} s, peak RSS "
              f"{res['rss_mb']:.0f} MB (directory {size / 1e6:.1f} MB = "
              f"{size / args.records:.0f} B per run)", flush=True)
        print(f"   baseline, its imports alone and one empty figure: {base['wall']:.2f} s, "
              f"peak RSS {base['rss_mb']:.0f} MB; the records add "
              f"{res['rss_mb'] - base['rss_mb']:.0f} MB", flush=True)
        if not args.skip_mc:
            print("4. real runs:", flush=True)
            paper_montecarlo(args.mc, tmp)
    print(f"load average at end (1, 5, 15 min): {load_average()}", flush=True)


if __name__ == "__main__":
    main()
