"""Measurements of the controllers alone, against the naive baseline of the same case."""

from __future__ import annotations

from dataclasses import dataclass, field

from benchmarks.steppers import controller_stepper, naive_stepper
from benchmarks.systems import TAU_D, Case, random_signal, random_system
from benchmarks.timing import Budget, per_step

CONTROLLERS = ("U1", "U2", "exact")


@dataclass
class Results:
    """Per-step seconds measured in this run, keyed by (what, controller, case).

    ``what`` is ``"alone"`` (controller alone) or ``"cosim"`` (full co-simulation step);
    the naive baseline of the same key is stored in :attr:`naive`. :attr:`extra` holds
    the other measurements (doStep from C, batch throughput, memory probes) and
    :attr:`notes` what could not be measured and why.
    """

    ours: dict = field(default_factory=dict)
    naive: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    def get(self, what: str, controller: str, case: Case):
        """(ours, naive) seconds per step, None where not measured."""
        key = (what, controller, case)
        return self.ours.get(key), self.naive.get(key)


def make_controller(name: str, case: Case, system, signal):
    """Our controller ``name`` for ``case`` (exact discretisation, dwell knowledge)."""
    from controllers.predictors import AveragePredictor, AveragingPredictor, ExactPredictor

    common = {"delay": case.delay, "h": case.h}
    if name == "U1":
        return AveragePredictor(system.A, system.B, system.A_bar, system.B_bar, system.K_bar,
                                tau_d=TAU_D, **common)
    if name == "U2":
        return AveragingPredictor(system.A, system.B, system.K, tau_d=TAU_D, **common)
    return ExactPredictor(system.A, system.B, system.K, signal=signal, **common)


def stepper_capacity(budget: Budget) -> int:
    """Steps a calibrated :func:`benchmarks.timing.per_step` may take, with margin."""
    return 16 + int((budget.repeats + 1.5) * budget.max_steps)


def time_ours_alone(name: str, case: Case, budget: Budget) -> float:
    """Seconds per step of our controller ``name`` alone (median of repeats)."""
    system = random_system(case)
    capacity = stepper_capacity(budget)
    signal = random_signal(case, (capacity + case.N + 4) * case.h)
    ctrl = make_controller(name, case, system, signal)
    return per_step(controller_stepper(ctrl, case, signal, capacity), budget)


def time_naive(name: str, case: Case, budget: Budget, *, plant: bool) -> float:
    """Seconds per step of the naive baseline (``plant``: with the Euler plant step)."""
    system = random_system(case)
    return per_step(naive_stepper(case, system, name, plant=plant), budget)


def measure_alone(results: Results, case: Case, budget: Budget, naive_budget: Budget,
                  controllers=CONTROLLERS, with_naive: bool = True) -> None:
    """Time each controller alone and its naive baseline for ``case`` into ``results``."""
    for name in controllers:
        key = ("alone", name, case)
        if with_naive:
            results.naive[key] = time_naive(name, case, naive_budget, plant=False)
        try:
            results.ours[key] = time_ours_alone(name, case, budget)
        except ImportError as exc:
            results.notes.append(f"{name} alone, {case.label}: not measured ({exc})")
