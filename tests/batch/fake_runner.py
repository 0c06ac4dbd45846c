"""A runner for the batch machinery tests: no FMU, deterministic, with injectable faults.

Behaviour is chosen by the spec's overrides (keys under ``fake.``):

- ``fake.die = "always"``: the worker process exits with ``os._exit(3)``;
  ``fake.die = "once"``: it exits on the first attempt only (marked by a file in
  ``marker_dir``);
- ``fake.sleep = s``: sleep s seconds inside the run (a C call: only an outside kill ends
  it early); ``fake.spin = s``: busy-loop s seconds in Python;
- ``fake.fail = "config" | "fmu"``: raise ConfigurationError / FMUError;
- ``fake.diverge = True``: return a ``diverged`` result;
- ``fake.invalid = True``: the spec cannot be prepared (rejected before the batch runs).

The trajectory is x_k = a^k x_0 with a drawn from the spec's signal seed, so J is a pure
function of the spec.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from orchestrator.batch import RunSpec, Task
from orchestrator.results import SimulationResult
from swdelay.errors import ConfigurationError, FMUError

FAKE_FMU = "f" * 64
FAKE_CONTENT = {"fake": "scenario"}


class FakeRunner:
    """See the module docstring. ``marker_dir`` holds the "died once" marks."""

    def __init__(self, marker_dir=None, steps: int = 50):
        self.marker_dir = None if marker_dir is None else str(marker_dir)
        self.steps = steps

    def prepare(self, spec: RunSpec) -> Task:
        over = spec.override_dict
        if over.get("fake.invalid"):
            raise ConfigurationError("fake.invalid: rejected")
        info = {"controller": over.get("controller.type", "U1"),
                "use_dwell_time": over.get("controller.use_dwell_time", True),
                "params": over, "pair_key": spec.pair_key("fake"),
                "cost_method": "trapezoid"}
        return Task.make(spec, FAKE_CONTENT, FAKE_FMU, info)

    def _maybe_die(self, task: Task, mode) -> None:
        if mode == "always":
            os._exit(3)
        if mode == "once":
            mark = Path(self.marker_dir) / f"{task.run_id}.died"
            if not mark.exists():
                mark.write_text("x")
                os._exit(3)

    def __call__(self, task: Task) -> SimulationResult:
        over = task.spec.override_dict
        self._maybe_die(task, over.get("fake.die"))
        if over.get("fake.sleep"):
            time.sleep(float(over["fake.sleep"]))
        if over.get("fake.spin"):
            end = time.monotonic() + float(over["fake.spin"])
            while time.monotonic() < end:
                pass
        if over.get("fake.fail") == "config":
            raise ConfigurationError("plant.D: fake invalid value")
        if over.get("fake.fail") == "fmu":
            raise FMUError("fmi2DoStep: fake error", status=3)
        seed = task.spec.signal_seed() or np.random.SeedSequence(len(task.run_id))
        a = 0.5 + np.random.default_rng(seed).random() * 0.4 * over.get("fake.gain", 1.0)
        k = np.arange(self.steps + 1)
        x = np.column_stack([a**k, -(a**k)])
        u = -0.5 * x[:, :1]
        status = "diverged" if over.get("fake.diverge") else "ok"
        return SimulationResult.from_arrays(k * 0.1, x, u, u, np.ones(k.size), np.zeros(k.size),
                                            x, attrs={"h": 0.1}, status=status,
                                            message="fake divergence" if status != "ok" else "")


class DiesOnArrival(FakeRunner):
    """A runner whose worker process dies while unpickling it, before saying "ready"."""

    def __setstate__(self, state):
        os._exit(4)
