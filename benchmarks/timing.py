"""Timing helpers: medians of per-step averages measured with ``time.perf_counter_ns``."""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass


@dataclass(frozen=True)
class Budget:
    """How long to measure one quantity.

    Attributes
    ----------
    seconds : float
        Target wall time of one repeat (the step count is calibrated to it).
    repeats : int
        Timed repeats; the median of their per-step averages is reported.
    max_steps : int
        Upper bound on the steps of one repeat.
    """

    seconds: float = 0.2
    repeats: int = 5
    max_steps: int = 20000


def elapsed_ns(fn, *args) -> int:
    """Wall time of one call ``fn(*args)`` in nanoseconds."""
    start = time.perf_counter_ns()
    fn(*args)
    return time.perf_counter_ns() - start


def calibrate(run, budget: Budget) -> int:
    """Steps per repeat so that ``run(steps)`` takes about ``budget.seconds``.

    ``run(1)`` and then ``run(8)`` warm up and estimate the cost; the result is at least 1.
    """
    elapsed_ns(run, 1)
    estimate = elapsed_ns(run, 8) / 8
    return int(max(1, min(budget.max_steps, budget.seconds * 1e9 / max(estimate, 1.0))))


def per_step(run, budget: Budget, steps: int | None = None) -> float:
    """Median over repeats of the mean time of one step of ``run(count)``, in seconds.

    Parameters
    ----------
    run : callable
        ``run(count)`` performs ``count`` further steps of a stateful loop.
    budget : Budget
    steps : int, optional
        Steps per repeat; calibrated from ``budget`` when omitted.

    Returns
    -------
    float
    """
    steps = calibrate(run, budget) if steps is None else steps
    elapsed_ns(run, max(1, steps // 4))
    samples = [elapsed_ns(run, steps) / steps for _ in range(budget.repeats)]
    return statistics.median(samples) * 1e-9


def median_call(fn, repeats: int) -> float:
    """Median wall time in seconds of ``repeats`` calls of ``fn()`` (after one warm-up)."""
    fn()
    return statistics.median(elapsed_ns(fn) for _ in range(repeats)) * 1e-9
