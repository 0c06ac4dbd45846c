"""Helpers for the plant FMU tests: an fmpy FMU2Slave wrapper with log capture."""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)

from fmus import PlantSpec

OK, WARNING, DISCARD, ERROR, FATAL = range(5)


@dataclass(frozen=True)
class BuiltFMU:
    """A built FMU: its file, an extracted copy and its model description."""

    path: Path
    unzipdir: str
    md: object

    @property
    def vr(self) -> dict[str, int]:
        return {v.name: v.valueReference for v in self.md.modelVariables}


class Plant:
    """One FMU2Slave instance with captured log messages and access by variable name.

    ``calls`` made through :meth:`call` return the FMI status instead of raising, so
    tests can assert Error statuses together with the log text.
    """

    def __init__(self, fmu: BuiltFMU, name: str = "plant", logging_on: bool = False):
        self.built = fmu
        self.vr = fmu.vr
        self.logs: list[tuple[int, str, str]] = []
        self.log_names: list[str | None] = []
        self.callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.callbacks.stepFinished = fmi2StepFinishedTYPE()
        self.callbacks.componentEnvironment = None
        self.fmu = FMU2Slave(guid=fmu.md.guid, unzipDirectory=fmu.unzipdir,
                             modelIdentifier=fmu.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        self.freed = False

    def _log(self, env, name, status, category, message):
        self.logs.append((status, category.decode(), message.decode()))
        self.log_names.append(name.decode() if name else None)

    # ------------------------------------------------------------------ raw access
    def call(self, fname: str, *args) -> int:
        """Call an FMI function on this instance and return its status (no exception).

        Functions fmpy does not load for a slave (Model Exchange ones) are taken from the
        shared library directly; pass their arguments as ctypes values.
        """
        f = self.fmu._functions.get(fname)
        if f is None:
            f = getattr(self.fmu.dll, fname)
            f.restype = ctypes.c_int
            return f(ctypes.c_void_p(self.fmu.component), *args)
        return f(self.fmu.component, *args)

    def expect_error(self, fname: str, *args, match: str) -> None:
        """Assert that a call returns fmi2Error and logged a message containing ``match``."""
        before = len(self.logs)
        status = self.call(fname, *args)
        assert status == ERROR, f"{fname} returned {status}, expected Error"
        new = [m for s, _, m in self.logs[before:] if s == ERROR]
        assert any(match in m for m in new), f"no Error log containing {match!r}: {new}"

    def messages(self) -> list[str]:
        return [m for _, _, m in self.logs]

    # ------------------------------------------------------------------ by name
    def set_values(self, values: dict) -> None:
        types = {v.name: v.type for v in self.built.md.modelVariables}
        reals = {k: v for k, v in values.items() if types[k] == "Real"}
        ints = {k: int(v) for k, v in values.items() if types[k] == "Integer"}
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], [float(v) for v in reals.values()])
        if ints:
            self.fmu.setInteger([self.vr[k] for k in ints], list(ints.values()))

    def get(self, *names) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def x(self) -> np.ndarray:
        n = sum(1 for k in self.vr if k.startswith("x["))
        return self.get(*(f"x[{r}]" for r in range(1, n + 1)))

    def u_delayed(self) -> np.ndarray:
        m = sum(1 for k in self.vr if k.startswith("u_delayed["))
        return self.get(*(f"u_delayed[{c}]" for c in range(1, m + 1)))

    def initialize(self, start: float = 0.0, stop: float | None = None, **params) -> None:
        """SetupExperiment, set parameters (FMI names; use ``params`` dict), exit init."""
        self.fmu.setupExperiment(startTime=start, stopTime=stop)
        self.fmu.enterInitializationMode()
        if params:
            self.set_values(params)
        self.fmu.exitInitializationMode()

    def initialize_spec(self, spec: PlantSpec, start: float = 0.0, stop=None) -> None:
        self.initialize(start, stop, **spec.start_values())

    def step(self, t: float, h: float, u=None, sigma: int | None = None) -> None:
        if sigma is not None:
            self.fmu.setInteger([self.vr["sigma"]], [int(sigma)])
        if u is not None:
            u = np.atleast_1d(u)
            self.fmu.setReal([self.vr[f"u[{c + 1}]"] for c in range(len(u))],
                             [float(v) for v in u])
        self.fmu.doStep(t, h)

    def serialize(self) -> bytes:
        state = self.fmu.getFMUstate()
        blob = self.fmu.serializeFMUstate(state)
        self.fmu.freeFMUstate(state)
        return blob

    def free(self) -> None:
        if not self.freed:
            self.fmu.freeInstance()
            self.freed = True



def matrices(spec_A, spec_B) -> dict:
    """FMI start values of A and B (shapes (p, n, n) and (p, n, m)) by structured name."""
    values = {}
    for name, M in (("A", np.asarray(spec_A)), ("B", np.asarray(spec_B))):
        for (i, r, c), v in np.ndenumerate(M):
            values[f"{name}[{i + 1},{r + 1},{c + 1}]"] = float(v)
    return values
