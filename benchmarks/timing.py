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


def calibrate(run, budget: Budget) -> tuple[int, float]:
    """Steps per repeat so that ``run(steps)`` takes about ``budget.seconds``.

    ``run(1)`` (a warm-up) and, unless that alone exceeds the budget, ``run(8)`` estimate
    the cost of one step.

    Returns
    -------
    steps : int
        At least 1, at most ``budget.max_steps``.
    first : float
        Nanoseconds of the first call ``run(1)``.
    """
    first = elapsed_ns(run, 1)
    if first > budget.seconds * 1e9:
        return 1, first
    estimate = elapsed_ns(run, 8) / 8
    steps = int(max(1, min(budget.max_steps, budget.seconds * 1e9 / max(estimate, 1.0))))
    return steps, first


def per_step(run, budget: Budget) -> float:
    """Median over repeats of the mean time of one step of ``run(count)``, in seconds.

    After calibration (:func:`calibrate`) and a warm-up of a quarter repeat, ``repeats``
    repeats are timed. A step slower than the whole budget is timed three times only (the
    first, warm-up call included), which bounds the time spent on the slow naive cases.

    Parameters
    ----------
    run : callable
        ``run(count)`` performs ``count`` further steps of a stateful loop.
    budget : Budget

    Returns
    -------
    float
    """
    steps, first = calibrate(run, budget)
    if first > budget.seconds * 1e9:
        samples = [first] + [elapsed_ns(run, 1) for _ in range(min(2, budget.repeats - 1))]
        return statistics.median(samples) * 1e-9
    elapsed_ns(run, max(1, steps // 4))
    samples = [elapsed_ns(run, steps) / steps for _ in range(budget.repeats)]
    return statistics.median(samples) * 1e-9


def median_call(fn, repeats: int) -> float:
    """Median wall time in seconds of ``repeats`` calls of ``fn()`` (after one warm-up)."""
    fn()
    return statistics.median(elapsed_ns(fn) for _ in range(repeats)) * 1e-9
