"""Stateful step loops to time: ``run(count)`` performs ``count`` further steps.

Every stepper is built outside the timed region (systems, signals, coefficient tables);
only the per-step work is inside ``run``. The naive steppers start at k0 = N + 1 with a
random history, so every step sees a full delay window (the steady state of a long run).
"""

from __future__ import annotations

import numpy as np

from benchmarks.naive import NaiveController, euler_step
from benchmarks.systems import TAU_D, Case, System, grid_modes, random_signal

#: Grid points a naive stepper can advance before it wraps back to k0.
NAIVE_CAPACITY = 50_000
#: Distinct random states fed to the controllers alone (cycled).
STATE_POOL = 1024


def naive_stepper(case: Case, system: System, controller: str, *, plant: bool,
                  literal: bool = False):
    """``run(count)`` steps of the naive baseline, with the Euler plant when ``plant``.

    ``literal`` evaluates every sum term by term (``benchmarks.naive.literal_power_sum``).
    """
    k0 = case.N + 1
    steps = k0 + NAIVE_CAPACITY
    signal = random_signal(case, (steps + case.N + 2) * case.h)
    modes = grid_modes(signal, case.h, steps + case.N + 2)
    ctrl = NaiveController(system.A, system.B, system.K, modes, controller=controller,
                           N=case.N, h=case.h, dwell_steps=round(TAU_D / case.h), steps=steps,
                           A_bar=system.A_bar, B_bar=system.B_bar, K_bar=system.K_bar,
                           literal=literal)
    rng = np.random.default_rng(1)
    ctrl.fill_history(k0, rng)
    x0 = rng.standard_normal(case.n)
    state = {"k": k0, "x": x0}

    def run(count: int) -> None:
        k, x = state["k"], state["x"]
        if k + count >= steps:
            k = k0
        for j in range(k, k + count):
            ctrl.step(j, x)
            if plant:
                x = euler_step(ctrl, j, x)
                if not np.all(np.abs(x) < 1e6):
                    x = x0
        state["k"], state["x"] = k + count, x

    return run


def controller_stepper(ctrl, case: Case, signal, capacity: int):
    """``run(count)`` calls of ``ctrl(t_k, x_k, sigma_k)`` on a random state pool.

    Parameters
    ----------
    ctrl : controllers.base.Controller
        Reset here to t0 = 0.
    case : Case
    signal : SwitchingSignal
        Supplies sigma(t_k); it must cover ``capacity`` steps.
    capacity : int
        Most steps the stepper will be asked for in total.
    """
    modes = [int(s) for s in grid_modes(signal, case.h, capacity)]
    rng = np.random.default_rng(2)
    states = list(rng.standard_normal((STATE_POOL, case.n)))
    ctrl.reset(0.0)
    state = {"k": 0}
    h = case.h

    def run(count: int) -> None:
        k = state["k"]
        if k + count > capacity:
            raise RuntimeError(f"stepper capacity {capacity} exceeded")
        for j in range(k, k + count):
            ctrl(j * h, states[j % STATE_POOL], modes[j])
        state["k"] = k + count

    return run
