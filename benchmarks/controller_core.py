"""Step cost of the C controller core against the Python controllers, in the same run.

Usage (from the repository root)::

    OPENBLAS_NUM_THREADS=1 python3 benchmarks/controller_core.py [--quick]

For U1, U2 and the exact predictor at the paper's sizes (n = 2, m = 1, p = 3) and
D/h in {1000, 10000}, three ways of taking one controller step (u_k, then reading the
prediction P as a co-simulation recording does):

- ``python``: ``controllers.predictors`` called per step;
- ``c call``: :class:`fmus.controller.CompiledController` called per step (ctypes);
- ``c core``: the core's own loop, ``CompiledController.step_many`` (no Python per step).

Each is timed on the same random states and modes, after a warm-up past the horizon,
as the best of several repeats. Ratios are python / c; the machine is shared, so only
ratios measured in this one run are meaningful.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from controllers import predictors  # noqa: E402
from controllers.exact import ExactPredictor  # noqa: E402
from fmus.controller import CompiledController  # noqa: E402
from orchestrator import Scenario  # noqa: E402


def make(kind: str, N: int):
    sc = Scenario.load("paper")
    h = sc.plant.D / N
    A, B, K = sc.plant.A, sc.plant.B, sc.gains()
    common = {"delay": sc.plant.D, "h": h}
    if kind == "U1":
        A_bar, B_bar, K_bar = sc.averages(K)
        py = predictors.AveragePredictor(A, B, A_bar, B_bar, K_bar, tau_d=0.9, **common)
    elif kind == "U2":
        py = predictors.AveragingPredictor(A, B, K, tau_d=0.9, **common)
    else:
        py = ExactPredictor(A, B, K, signal=sc.signal(), **common)
    return py, CompiledController.like(py.describe()), sc.signal(), h


def per_step(run, count: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        run(count)
        best = min(best, time.perf_counter() - t)
    return best / count


def measure(kind: str, N: int, count: int, repeats: int) -> dict[str, float]:
    py, c, signal, h = make(kind, N)
    total = N + 50 + count * repeats * 3
    sigmas = signal.modes_on_grid(h, total)
    xs = np.random.default_rng(1).normal(size=(total, 2))
    for ctrl in (py, c):
        for k in range(N + 50):
            ctrl(k * h, xs[k], int(sigmas[k]))
            _ = ctrl.prediction
    state = {"py": N + 50, "c": N + 50, "core": N + 50}

    def calls(ctrl, key):
        def run(n_steps):
            k0 = state[key]
            for k in range(k0, k0 + n_steps):
                ctrl(k * h, xs[k], int(sigmas[k]))
                _ = ctrl.prediction
            state[key] = k0 + n_steps
        return run

    core = CompiledController.like(py.describe())
    core.step_many(xs[:N + 50], sigmas[:N + 50])

    def many(n_steps):
        k0 = state["core"]
        core.step_many(xs[k0:k0 + n_steps], sigmas[k0:k0 + n_steps])
        state["core"] = k0 + n_steps

    return {"python": per_step(calls(py, "py"), count, repeats),
            "c call": per_step(calls(c, "c"), count, repeats),
            "c core": per_step(many, count, repeats)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    args = ap.parse_args(argv)
    count, repeats = (300, 2) if args.quick else (2000, 5)
    print("| law | D/h | python us/step | c call us/step | c core us/step | python / c call "
          "| python / c core |")
    print("|---|---|---|---|---|---|---|")
    for N in (1000, 10000):
        for kind in ("U1", "U2", "exact"):
            r = measure(kind, N, count, repeats)
            us = {key: 1e6 * value for key, value in r.items()}
            print(f"| {kind} | {N} | {us['python']:.2f} | {us['c call']:.2f} | "
                  f"{us['c core']:.3f} | {r['python'] / r['c call']:.1f}x | "
                  f"{r['python'] / r['c core']:.1f}x |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
