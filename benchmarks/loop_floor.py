"""Where a Python-loop step goes: the loop's own floor, the controller alone, the full step.

Usage: ``python benchmarks/loop_floor.py [--cpu] [U1 U2 exact]`` (paper sizes n = 2,
m = 1, p = 3, D/h = 1000).

For each controller it prints

- the full co-simulation step of :meth:`orchestrator.cosim.CoSimulation.run` (run of
  11 500 steps minus run of 1 500, median of 5);
- ``controller(t_k, x_k, sigma_k)`` followed by reading ``prediction``, alone, over the
  same grid and signal (12 000 calls from t = 0, random states);

and once the loop's floor: the same runs with a do-nothing controller (returns a constant
u, fixed tau and prediction), i.e. the FMI calls, the recording and the checks alone.
``--cpu`` times with this thread's CPU time (``time.thread_time``) instead of the wall
clock, which is far less sensitive to the other load of a shared machine.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from benchmarks.systems import Case  # noqa: E402

CASE = Case(2, 1, 3, 1000)


class Constant:
    """A controller that does nothing: the loop's own cost per step."""

    n_states, n_inputs, h, delay, tau = CASE.n, CASE.m, CASE.h, CASE.delay, 0.0

    def __init__(self):
        self.prediction = np.zeros(CASE.n)
        self._u = np.zeros(CASE.m)

    def reset(self, t0=0.0, x0=None, u_history=None):
        """Nothing to forget."""

    def __call__(self, t, x, sigma):
        return self._u


def full_step(timer) -> float:
    """Seconds per co-simulation step: (run of 11 500 - run of 1 500) / 10 000, median."""
    samples = []
    for _ in range(5):
        short = timer.seconds(1500)
        samples.append((timer.seconds(11500) - short) / 10000)
    return float(np.median(samples))


def controller_alone(ctrl, signal, clock) -> float:
    """Seconds per call + prediction read, 12 000 grid points from t = 0."""
    ctrl.reset(0.0)
    states = np.random.default_rng(0).standard_normal((12000, CASE.n)) * 0.1
    modes = signal.modes_on_grid(CASE.h, 12000).tolist()
    start = clock()
    for k in range(12000):
        ctrl(k * CASE.h, states[k], modes[k])
        ctrl.prediction  # noqa: B018 - the property computes it
    return (clock() - start) / 12000


def main(argv: list[str]) -> int:
    """Print the three parts in microseconds per step."""
    from benchmarks.loop import CosimTimer

    cpu = "--cpu" in argv
    names = [a for a in argv if a != "--cpu"] or ["U1", "U2", "exact"]
    if any(n.startswith("-") or n not in ("U1", "U2", "exact") for n in names):
        print("usage: loop_floor.py [--cpu] [U1|U2|exact ...]", file=sys.stderr)
        return 2
    if cpu:        # every clock the timers read becomes this thread's CPU time
        time.perf_counter_ns, time.perf_counter = time.thread_time_ns, time.thread_time
    clock = time.perf_counter
    print(f"{CASE.label}, {'thread CPU time' if cpu else 'wall time'}, "
          f"load {os.getloadavg()[0]:.1f}")
    print("| controller | full step | controller + prediction alone |")
    print("|---|---|---|")
    timer = None
    for name in names:
        timer = CosimTimer(CASE, name, 12000)
        step = full_step(timer)
        alone = controller_alone(timer.controller, timer.signal, clock)
        print(f"| {name} | {step * 1e6:.2f} us | {alone * 1e6:.2f} us |")
        timer.close()
    timer = CosimTimer(CASE, names[0], 12000)
    timer.controller = Constant()
    print(f"| (do-nothing controller: the loop's floor) | {full_step(timer) * 1e6:.2f} us | |")
    timer.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
