"""Measurements of the controllers alone, against the naive baseline of the same case."""

from __future__ import annotations

from dataclasses import dataclass, field

from benchmarks.steppers import controller_stepper, naive_stepper
from benchmarks.systems import TAU_D, Case, random_signal, random_system
from benchmarks.timing import Budget, Sampler, interleaved, stepper_sampler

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
    from controllers import registry
    from controllers.protocol import ControllerInputs

    inputs = ControllerInputs(A=system.A, B=system.B, K=system.K, h=case.h, delay=case.delay,
                              tau_d=TAU_D, signal=signal,
                              averages=(system.A_bar, system.B_bar, system.K_bar))
    return registry.build(name, inputs)


def stepper_capacity(budget: Budget) -> int:
    """Steps a calibrated sampler may take over all its rounds, with margin."""
    return 16 + int((budget.repeats + 1.5) * budget.max_steps)


def ours_sampler(name: str, case: Case, budget: Budget) -> Sampler:
    """Sampler of our controller ``name`` alone for ``case``."""
    system = random_system(case)
    capacity = stepper_capacity(budget)
    signal = random_signal(case, (capacity + case.N + 4) * case.h)
    ctrl = make_controller(name, case, system, signal)
    return stepper_sampler(controller_stepper(ctrl, case, signal, capacity), budget)


def naive_sampler(name: str, case: Case, budget: Budget, *, plant: bool,
                  literal: bool = False) -> Sampler:
    """Sampler of the naive baseline (``plant``: with the Euler plant step; ``literal``:
    the scripts' term-by-term loop)."""
    system = random_system(case)
    return stepper_sampler(naive_stepper(case, system, name, plant=plant, literal=literal),
                           budget)


def time_naive(name: str, case: Case, budget: Budget, *, plant: bool) -> float:
    """Median seconds per step of the naive baseline, measured on its own."""
    return interleaved([naive_sampler(name, case, budget, plant=plant)], budget)[0]


def measure_alone(results: Results, cases, budget: Budget, naive_budget: Budget,
                  controllers=CONTROLLERS) -> None:
    """Time each controller alone and its naive baseline for every case into ``results``.

    For one controller, the naive and our samplers of all cases are sampled in the same
    rounds (:func:`benchmarks.timing.interleaved`), so every ratio between them -- naive
    vs ours, and one case vs another -- comes from the same stretch of machine time.
    """
    for name in controllers:
        keys, samplers = [], []
        for case in cases:
            try:
                ours = ours_sampler(name, case, budget)
            except ImportError as exc:
                results.notes.append(f"{name} alone, {case.label}: not measured ({exc})")
                continue
            samplers += [naive_sampler(name, case, naive_budget, plant=False), ours]
            keys.append(("alone", name, case))
        values = interleaved(samplers, budget)
        for i, key in enumerate(keys):
            results.naive[key], results.ours[key] = values[2 * i], values[2 * i + 1]
