"""Timing helpers: medians of per-step averages measured with ``time.perf_counter_ns``.

Quantities that are compared with each other (ours vs naive, p = 30 vs p = 3, D/h = 10^4
vs 10^3) are sampled **interleaved**: one repeat of each in turn, round after round, and the
median of each is taken at the end. A drift of the machine's load then moves all of them
alike instead of biasing whichever happened to be measured later.
"""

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
        Timed repeats (rounds); the median of their per-step averages is reported.
    max_steps : int
        Upper bound on the steps of one repeat.
    """

    seconds: float = 0.2
    repeats: int = 5
    max_steps: int = 20000


#: Rounds used instead of ``Budget.repeats`` when a single step exceeds the whole budget.
SLOW_REPEATS = 3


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


@dataclass
class Sampler:
    """One repeat of a measurement per call: ``sample()`` returns seconds per step.

    Attributes
    ----------
    sample : callable
        ``sample() -> float``.
    slow : bool
        True when one step exceeds the budget (the group then uses :data:`SLOW_REPEATS`).
    """

    sample: object
    slow: bool = False


def stepper_sampler(run, budget: Budget) -> Sampler:
    """Calibrate and warm up ``run(count)`` (a stateful step loop); sample repeats of it.

    The warm-up is a quarter repeat after the calibration calls; a step slower than the
    whole budget is sampled one step at a time.
    """
    steps, first = calibrate(run, budget)
    slow = first > budget.seconds * 1e9
    if not slow:
        elapsed_ns(run, max(1, steps // 4))
    return Sampler(lambda: elapsed_ns(run, steps) / steps * 1e-9, slow)


def interleaved(samplers: list[Sampler], budget: Budget) -> list[float]:
    """Median seconds per step of each sampler, sampled round-robin.

    Parameters
    ----------
    samplers : list of Sampler
    budget : Budget
        ``budget.repeats`` rounds (:data:`SLOW_REPEATS` if any sampler is slow).

    Returns
    -------
    list of float
        In the order of ``samplers``.
    """
    rounds = SLOW_REPEATS if any(s.slow for s in samplers) else budget.repeats
    samples = [[] for _ in samplers]
    for _ in range(rounds):
        for store, sampler in zip(samples, samplers):
            store.append(sampler.sample())
    return [statistics.median(values) for values in samples]


def per_step(run, budget: Budget) -> float:
    """Median seconds per step of ``run(count)`` alone (see :func:`interleaved`)."""
    return interleaved([stepper_sampler(run, budget)], budget)[0]
