"""The closed-loop co-simulation master: one FMI 2 or FMI 3 Co-Simulation FMU, one controller.

:class:`CoSimulation` drives the FMU through :class:`fmpy.fmi2.FMU2Slave` (FMI 3:
:class:`fmpy.fmi3.FMU3Slave`, its arrays seen element by element as ``x[1]``, ``A[1,2,1]``
so that ports and start values have the same names) and follows the
timing contract of ``docs/architecture.md``: on the grid t_k = t0 + k h (integer k) it
(1) reads x(t_k), (2) sets sigma(t_k), (3) calls the controller, (4) sets u = u_k and
(5) calls doStep(t_k, h). The FMU is extracted once and one instance is reused across runs
(``fmi2Reset``); the FMU's log goes to the :mod:`logging` logger ``"swdelay.fmu"``.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import importlib.metadata
import itertools
import logging
import math
import platform
import re
import shutil
import time
import weakref
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave

from orchestrator.results import SimulationResult
from swdelay.errors import ConfigurationError, DimensionError, FMUError

FMU_LOGGER = logging.getLogger("swdelay.fmu")

# fmpy's native logger proxy (fmpy.logging.addLoggerProxy) keeps ONE process-wide pointer
# to the last Python logger it was given, and fmpy's own default callbacks go through it
# too. So the callbacks are created once per process and never freed, and each message is
# routed to its CoSimulation by instance name (a per-object callback would leave a
# dangling pointer once that object is collected: a segfault in the next FMU that logs).
_LOG_ROUTES: dict[bytes, weakref.ref] = {}
_INSTANCE_NUMBERS = itertools.count(1)
_CALLBACKS: list[fmi2CallbackFunctions] = []


def _route_log(env, instance, status, category, message) -> None:
    text = message.decode("utf-8", "replace") if message else ""
    cat = category.decode("utf-8", "replace") if category else ""
    ref = _LOG_ROUTES.get(instance or b"")
    sim = ref() if ref is not None else None
    if sim is not None:
        sim._log(status, cat, text)
    else:
        name = instance.decode("utf-8", "replace") if instance else "?"
        FMU_LOGGER.log(_LEVELS.get(status, logging.ERROR), "%s [%s] %s", name, cat, text)


def _shared_callbacks() -> fmi2CallbackFunctions:
    """The process-wide FMI callbacks (logger routed by instance name, calloc/free)."""
    if not _CALLBACKS:
        from fmpy import calloc, free

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_route_log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        except (ImportError, OSError, AttributeError):  # messages arrive unformatted
            pass
        _CALLBACKS.append(callbacks)
    return _CALLBACKS[0]
_LEVELS = {0: logging.DEBUG, 1: logging.WARNING, 2: logging.WARNING, 3: logging.ERROR,
           4: logging.CRITICAL}
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_INDEXED = re.compile(r"^(?P<base>[A-Za-z_]\w*)\[(?P<idx>[\d,\s]+)\]$")


@dataclass(frozen=True)
class PortMap:
    """FMU variable names of the loop's ports.

    Parameters
    ----------
    states : sequence of str, optional
        Real outputs read as x (default: every ``x[i]`` of the FMU, in index order).
    inputs : sequence of str, optional
        Real inputs set to u (default: every ``u[i]``).
    mode : str or None
        Integer (or Real) input set to sigma; ``None`` for an FMU without one
        (default ``"sigma"``).
    delayed_inputs : sequence of str or None, optional
        Outputs recorded as ``u_delayed`` (default: every ``u_delayed[i]``, if any).
    """

    states: Sequence[str] | None = None
    inputs: Sequence[str] | None = None
    mode: str | None = "sigma"
    delayed_inputs: Sequence[str] | None = None


def _indexed(names, base: str) -> list[str]:
    found = []
    for name in names:
        match = _INDEXED.match(name)
        if match and match["base"] == base and "," not in match["idx"]:
            found.append((int(match["idx"]), name))
    return [name for _, name in sorted(found)]


def sha256_file(path) -> str:
    """SHA-256 of a file, hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def package_versions() -> dict[str, str]:
    """Versions of swdelay and the libraries a result depends on (a fresh copy)."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str]:
    """Looked up once per process: importlib.metadata costs milliseconds per run."""
    out = {"python": platform.python_version()}
    for name in ("swdelay", "fmpy", "numpy", "scipy", "pandas"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


class _Buffers:
    """ctypes value-reference and value arrays allocated once, with NumPy views.

    ``size`` is the number of values (FMI 3: a value reference of an array takes all
    its elements); by default one per value reference.
    """

    def __init__(self, vrs: Sequence[int], ctype=ctypes.c_double, size: int | None = None):
        self.n = len(vrs)
        size = self.n if size is None else size
        self.vr = (ctypes.c_uint * max(self.n, 1))(*vrs)
        self.values = (ctype * max(size, 1))()
        self.view = np.ctypeslib.as_array(self.values)[:size]


@dataclass(frozen=True)
class _Element:
    """One element of an FMI 3 variable, named and typed like an FMI 2 scalar."""

    name: str
    type: str
    causality: str
    variability: str
    initial: str | None
    start: str | None
    valueReference: int
    index: int
    size: int


_FMI3_TYPES = {"Float64": "Real", "Float32": "Real", "Int32": "Integer"}


def _elements(md) -> dict[str, _Element]:
    """Every element of an FMI 3 model's variables by FMI 2 style name (``A[1,2,1]``)."""
    out = {}
    for var in md.modelVariables:
        dims = [int(d.start) for d in var.dimensions]
        size = int(np.prod(dims)) if dims else 1
        starts = str(var.start).split() if var.start is not None else [None] * size
        names = ([var.name] if not dims else
                 [f"{var.name}[{','.join(str(i + 1) for i in idx)}]"
                  for idx in np.ndindex(*dims)])
        for k, name in enumerate(names):
            out[name] = _Element(name, _FMI3_TYPES.get(var.type, var.type), var.causality,
                                 var.variability, var.initial,
                                 starts[k] if k < len(starts) else None,
                                 var.valueReference, k, size)
    return out


class CoSimulation:
    """Closed-loop co-simulation of an FMI 2 Co-Simulation FMU with a controller.

    Parameters
    ----------
    fmu_path : path-like
        The ``.fmu`` file. It is extracted once (to a temporary folder removed by
        :meth:`close`).
    ports : PortMap, optional
        Names of the state outputs, the control inputs, the mode input and the delayed
        inputs; defaults to the swdelay plant's ``x[i]``, ``u[i]``, ``sigma``,
        ``u_delayed[i]``.
    timeout : float, optional
        Default wall-clock limit of a run in seconds (status ``"timeout"``).
    debug_logging : bool
        Passed to ``fmi2Instantiate(loggingOn=...)``.
    fmi_call_logger : callable, optional
        fmpy's FMI call trace (e.g. ``print``).

    Examples
    --------
    >>> with CoSimulation("plant.fmu") as sim:                       # doctest: +SKIP
    ...     result = sim.run(controller, signal, h=1e-3, T=10.0, start_values={"D": 1.0})
    """

    def __init__(self, fmu_path, ports: PortMap | None = None, *, timeout: float | None = None,
                 debug_logging: bool = False, fmi_call_logger=None):
        self.fmu_path = Path(fmu_path)
        if not self.fmu_path.is_file():
            raise ConfigurationError(f"fmu_path: {str(self.fmu_path)!r} does not exist")
        self.timeout = timeout
        self.debug_logging = debug_logging
        self.fmi_call_logger = fmi_call_logger
        try:
            self.model_description = read_model_description(str(self.fmu_path))
        except Exception as exc:  # fmpy raises ValidationError, BadZipFile, KeyError, ...
            raise ConfigurationError(f"{self.fmu_path.name}: cannot read the model "
                                     f"description: {exc}") from exc
        md = self.model_description
        if md.coSimulation is None:
            raise ConfigurationError(f"{self.fmu_path.name}: not a Co-Simulation FMU")
        if md.fmiVersion[:2] not in ("2.", "3."):
            raise ConfigurationError(f"{self.fmu_path.name}: FMI {md.fmiVersion}; "
                                     "CoSimulation drives FMI 2.0 and 3.0 FMUs")
        self.fmi_version = int(md.fmiVersion[0])
        self.variables = (_elements(md) if self.fmi_version == 3
                          else {v.name: v for v in md.modelVariables})
        self.ports = self._resolve_ports(ports or PortMap())
        self.sha256 = sha256_file(self.fmu_path)
        self._unzipdir: str | None = None
        self._fmu: FMU2Slave | None = None
        self._state = "closed"        # closed | fresh | used | broken
        self.log_tail: deque[str] = deque(maxlen=50)
        self._instance_name = f"swdelay-{next(_INSTANCE_NUMBERS)}"
        _LOG_ROUTES[self._instance_name.encode()] = weakref.ref(self)
        self._callbacks = _shared_callbacks()

    # -- setup ------------------------------------------------------------------------

    def _resolve_ports(self, ports: PortMap) -> PortMap:
        names = list(self.variables)
        states = list(ports.states) if ports.states is not None else _indexed(names, "x")
        inputs = list(ports.inputs) if ports.inputs is not None else _indexed(names, "u")
        delayed = (list(ports.delayed_inputs) if ports.delayed_inputs is not None
                   else _indexed(names, "u_delayed"))
        mode = ports.mode
        if mode == "sigma" and mode not in self.variables:
            mode = None                # the default port is optional
        problems = []
        for role, group, causality in (("state", states, "output"), ("input", inputs, "input"),
                                       ("delayed input", delayed, "output"),
                                       ("mode", [mode] if mode else [], "input")):
            for name in group:
                var = self.variables.get(name)
                if var is None:
                    problems.append(f"{role} port {name!r}: no such variable in "
                                    f"{self.fmu_path.name}")
                elif var.causality != causality:
                    problems.append(f"{role} port {name!r}: causality {var.causality!r}, "
                                    f"expected {causality!r}")
                elif role != "mode" and var.type != "Real":
                    problems.append(f"{role} port {name!r}: type {var.type}, expected Real")
        if not states:
            problems.append(f"{self.fmu_path.name}: no state outputs (x[i]); pass "
                            "ports=PortMap(states=[...])")
        if self.fmi_version == 3 and not problems:
            for group in (states, inputs, delayed):
                if self._arrays(group) is None:
                    problems.append(f"ports {list(group)}: an FMI 3 port group must be whole "
                                    "arrays, element by element in order")
        if problems:
            raise ConfigurationError(problems)
        return PortMap(tuple(states), tuple(inputs), mode, tuple(delayed))

    def _log(self, status: int, category: str, text: str) -> None:
        """Keep the FMU's message for error reports and forward it to ``swdelay.fmu``."""
        self.log_tail.append(f"[{_STATUS[status] if 0 <= status < 6 else status}] {text}")
        FMU_LOGGER.log(_LEVELS.get(status, logging.ERROR), "%s [%s] %s",
                       self.fmu_path.stem, category, text)

    def _arrays(self, names) -> list[int] | None:
        """FMI 3: the value references of the whole arrays ``names`` are, or None."""
        vrs, k = [], 0
        while k < len(names):
            first = self.variables[names[k]]
            run = [v.name for v in self.variables.values()
                   if v.valueReference == first.valueReference]
            if first.index != 0 or list(names[k:k + first.size]) != run:
                return None
            vrs.append(first.valueReference)
            k += first.size
        return vrs

    def _buffers(self, names, ctype=ctypes.c_double) -> _Buffers:
        if self.fmi_version == 3:
            return _Buffers(self._arrays(names), ctype, size=len(names))
        return _Buffers([self.variables[v].valueReference for v in names], ctype)

    def _instance(self) -> FMU2Slave:
        """Return a ready instance: instantiate once, fmi2Reset between runs."""
        if self._state == "used":
            try:
                self._fmu.reset()
                self._state = "fresh"
            except FMICallException:
                self._state = "broken"
        if self._state == "broken":
            self._free()
        if self._state == "closed":
            if self._unzipdir is None:
                self._unzipdir = extract(str(self.fmu_path))
            md = self.model_description
            slave = FMU3Slave if self.fmi_version == 3 else FMU2Slave
            self._fmu = slave(guid=md.guid, unzipDirectory=self._unzipdir,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=self._instance_name,
                              fmiCallLogger=self.fmi_call_logger)
            if self.fmi_version == 3:
                ref = weakref.ref(self)

                def log3(env, status, category, message, _ref=ref):
                    sim = _ref()
                    if sim is not None:
                        sim._log(status, (category or b"").decode("utf-8", "replace"),
                                 (message or b"").decode("utf-8", "replace"))

                self._fmu.instantiate(loggingOn=self.debug_logging, logMessage=log3)
            else:
                self._fmu.instantiate(callbacks=self._callbacks, loggingOn=self.debug_logging)
            self._state = "fresh"
        return self._fmu

    def _free(self) -> None:
        if self._fmu is not None:
            try:
                self._fmu.freeInstance()
            except (FMICallException, OSError):
                pass
        self._fmu, self._state = None, "closed"

    def reset(self) -> None:
        """Bring the instance back to the instantiated state (``fmi2Reset``)."""
        if self._state in ("used", "broken"):
            self._instance()

    def close(self) -> None:
        """Free the instance, unload the library and delete the extracted files."""
        self._free()
        if self._unzipdir is not None:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    def __enter__(self) -> CoSimulation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    # -- start values -----------------------------------------------------------------

    def check_start_values(self, start_values: Mapping[str, object]) -> None:
        """Raise ConfigurationError listing every unknown or non-settable name."""
        problems = []
        for name, value in start_values.items():
            var = self.variables.get(name)
            if var is None:
                close = [n for n in self.variables if n.split("[")[0] == name.split("[")[0]]
                hint = f" (e.g. {close[0]!r})" if close else ""
                problems.append(f"start value {name!r}: no such variable in "
                                f"{self.fmu_path.name}{hint}")
            elif not _settable(var):
                problems.append(f"start value {name!r}: causality {var.causality!r}, "
                                f"variability {var.variability!r} cannot be set")
            elif var.type in ("Real",) and not _is_real(value):
                problems.append(f"start value {name!r}: expected a real number, got {value!r}")
            elif var.type in ("Integer", "Enumeration") and not _is_int(value):
                problems.append(f"start value {name!r}: expected an integer, got {value!r}")
        if problems:
            raise ConfigurationError(problems)

    def _apply_start_values(self, fmu: FMU2Slave, start_values: Mapping[str, object]) -> None:
        if self.fmi_version == 3:
            self._apply_start_values_fmi3(fmu, start_values)
            return
        groups: dict[str, tuple[list[int], list]] = {}
        for name, value in start_values.items():
            var = self.variables[name]
            vrs, vals = groups.setdefault(var.type, ([], []))
            vrs.append(var.valueReference)
            vals.append(value)
        setters = {"Real": fmu.setReal, "Integer": fmu.setInteger,
                   "Enumeration": fmu.setInteger, "Boolean": fmu.setBoolean,
                   "String": fmu.setString}
        for kind, (vrs, vals) in groups.items():
            if kind == "Real":
                vals = [float(v) for v in vals]
            elif kind in ("Integer", "Enumeration"):
                vals = [int(v) for v in vals]
            setters[kind](vrs, vals)

    def _apply_start_values_fmi3(self, fmu: FMU3Slave, start_values) -> None:
        """Set whole arrays: the given elements over the start values of the others."""
        arrays: dict[int, list] = {}
        for name, value in start_values.items():
            var = self.variables[name]
            if var.valueReference not in arrays:
                arrays[var.valueReference] = [
                    _parse_start(v) for v in self.variables.values()
                    if v.valueReference == var.valueReference]
            arrays[var.valueReference][var.index] = value
        for vr, values in arrays.items():
            kind = next(v.type for v in self.variables.values() if v.valueReference == vr)
            if kind == "Real":
                fmu.setFloat64([vr], [float(v) for v in values])
            else:
                fmu.setInt32([vr], [int(v) for v in values])

    def default_start_values(self) -> dict[str, object]:
        """Start values declared in the model description (parameters and inputs)."""
        out = {}
        for name, var in self.variables.items():
            if var.start is not None and _settable(var):
                out[name] = _parse_start(var)
        return out

    # -- running ----------------------------------------------------------------------

    def run(self, controller, signal, h: float, T: float, *, start_values=None,
            u_history=None, t0: float = 0.0, timeout: float | None = None,
            attrs: Mapping | None = None, engine: str = "python",
            record_prediction: bool = True) -> SimulationResult:
        """Run one closed loop from t0 to t0 + T with step h.

        Parameters
        ----------
        controller : controllers.protocol.ControllerProtocol
            Any object with what the loop reads (a :class:`controllers.base.Controller`
            has it all): ``reset(t0, x0=, u_history=)``, called first with the FMU's
            x(t0) and ``u_history``; ``controller(t_k, x_k, sigma_k) -> u_k`` at each
            grid point, after which ``tau`` and ``prediction`` are recorded; and
            ``n_states``, ``n_inputs`` and ``h``, checked against the FMU's ports and
            the step before the run. Optional: ``n_modes`` (checked against the signal)
            and ``describe()`` (stored as ``attrs["controller"]``).
        signal : SwitchingSignal
            sigma(t); its instants must lie on the grid (error naming them otherwise).
        h, T : float
            Communication step and horizon; T must be a multiple of h.
        start_values : mapping, optional
            FMI variable name -> value, checked against the model description first.
        u_history : array_like, optional
            The constant input on [-D, 0) given to the controller (default: the FMU's
            ``u_history[i]`` start values, else zeros).
        timeout : float, optional
            Wall-clock limit in seconds (default: the constructor's).
        attrs : mapping, optional
            Extra metadata merged into the result's ``attrs`` (e.g. the scenario).
        engine : {"python", "compiled"}
            ``"python"`` (the reference) calls ``controller`` at every grid point;
            ``"compiled"`` runs the whole loop in one C call with the controller's C twin
            (:mod:`orchestrator.engine`; swdelay's predictor controllers, FMI 2 FMUs).
            Stored as ``attrs["engine"]``.
        record_prediction : bool
            Record the prediction column ``P`` (NaN otherwise; it is only read for the
            recording).

        Returns
        -------
        SimulationResult
            Status ``"ok"``, ``"diverged"`` (FMU divergence guard, non-finite state or
            control), ``"fmu_error"`` or ``"timeout"``; a failed run keeps its rows.
        """
        from orchestrator.engine import check_compiled, check_engine, compiled_twin

        start_values = dict(start_values or {})
        self.check_start_values(start_values)
        n_steps = _n_steps(h, T)
        sigmas = self._check_loop(controller, signal, h, n_steps)
        stepper = controller
        if check_engine(engine) == "compiled":
            check_compiled(self)
            stepper = compiled_twin(controller)
        merged = {**self.default_start_values(), **start_values}
        u_hist = self._u_history(u_history, merged)
        rec = _Recording(n_steps, len(self.ports.states), len(self.ports.inputs))
        limit = self.timeout if timeout is None else timeout
        wall = time.perf_counter()
        with one_blas_thread():
            status, message = self._run_loop(stepper, sigmas, h, t0, n_steps, start_values,
                                             u_hist, limit, rec, engine,
                                             record_prediction)
        wall = time.perf_counter() - wall
        meta = self._attrs(controller, h, T, t0, merged, start_values, u_hist, wall)
        meta["engine"] = engine
        meta.update(attrs or {})
        return rec.result(t0, h, sigmas, meta, status, message)

    def _check_loop(self, controller, signal, h, n_steps) -> np.ndarray:
        problems = []
        n, m = len(self.ports.states), len(self.ports.inputs)
        for attr, want, names in (("n_states", n, self.ports.states),
                                  ("n_inputs", m, self.ports.inputs)):
            got = getattr(controller, attr, want)
            if got != want:
                problems.append(f"controller.{attr} = {got} but the FMU has {want} "
                                f"({', '.join(names)})")
        p = getattr(controller, "n_modes", None)
        if p is not None and int(np.max(signal.modes)) > p:
            problems.append(f"signal uses mode {int(np.max(signal.modes))} but the controller "
                            f"has {p} modes")
        ch = getattr(controller, "h", h)
        if not math.isclose(ch, h, rel_tol=1e-9):
            problems.append(f"controller.h = {ch!r} differs from the step h = {h!r}")
        if problems:
            raise DimensionError(problems)
        return signal.modes_on_grid(h, n_steps)

    def _u_history(self, u_history, merged) -> np.ndarray:
        m = len(self.ports.inputs)
        if u_history is not None:
            return np.asarray(u_history, dtype=float).reshape(m)
        names = [f"u_history[{i + 1}]" for i in range(m)]
        if all(name in merged for name in names):
            return np.array([float(merged[name]) for name in names])
        return np.zeros(m)

    def _run_loop(self, controller, sigmas, h, t0, n_steps, start_values, u_hist, limit, rec,
                  engine="python", record_prediction=True):
        fmu = self._instance()
        initialized = False
        try:
            if self.fmi_version == 3:
                self._apply_start_values(fmu, start_values)
                fmu.enterInitializationMode(startTime=t0, stopTime=t0 + n_steps * h)
            else:
                fmu.setupExperiment(startTime=t0, stopTime=t0 + n_steps * h)
                self._apply_start_values(fmu, start_values)
                fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            initialized = True
            if engine == "compiled":
                from orchestrator.engine import compiled_steps

                status, message = compiled_steps(self, fmu, controller, sigmas, h, t0,
                                                 n_steps, u_hist, limit, rec,
                                                 record_prediction)
            else:
                status, message = self._steps(fmu, controller, sigmas, h, t0, n_steps,
                                              u_hist, limit, rec, record_prediction)
        except FMICallException as exc:
            self._state = "broken"
            status, message = self._fmu_failure(exc, initialized, rec)
        finally:
            if self._state != "broken":
                self._terminate(fmu)
        return status, message

    def _terminate(self, fmu: FMU2Slave) -> None:
        try:
            fmu.terminate()
            self._state = "used"
        except FMICallException:
            self._state = "broken"

    def _fmu_failure(self, exc: FMICallException, initialized: bool, rec) -> tuple[str, str]:
        tail = " | ".join(list(self.log_tail)[-3:])
        where = f"at t = {rec.t_fail:g}" if initialized else "before the first step"
        text = f"{exc} {where}" + (f"; FMU log: {tail}" if tail else "")
        if not initialized:
            raise FMUError(f"{self.fmu_path.name}: initialization failed: {text}", exc.status)
        diverged = any("diverged" in line for line in list(self.log_tail)[-5:])
        return ("diverged" if diverged else "fmu_error"), text

    def _raw(self, fmu: FMU2Slave, name: str):
        """The ctypes function fmpy configured, called without fmpy's per-call wrapper.

        fmpy's ``_call`` costs a few microseconds per call; here the status is checked
        inline instead (anything above Warning raises ``FMICallException`` as fmpy does).
        With an ``fmi_call_logger`` the wrapped method is used so that every call is traced.
        """
        if self.fmi_call_logger is not None:
            return getattr(fmu, name)
        func = fmu._functions[name]

        def call(*args, _func=func, _name=name):
            status = _func(*args)
            if status > 1:
                raise FMICallException(function=_name, status=status)
            return status

        return call

    def _steps(self, fmu, controller, sigmas, h, t0, n_steps, u_hist, limit, rec,
               record_prediction=True):
        """The loop of the timing contract; one preallocated ctypes array per port group."""
        comp = fmu.component
        if self.fmi_version == 3:
            get_real, set_real, set_int, do_step = self._fmi3_calls(fmu)
        elif self.fmi_call_logger is not None:       # fmpy's wrappers trace every call
            get_real, set_real, set_int, do_step = (getattr(fmu, name) for name in (
                "fmi2GetReal", "fmi2SetReal", "fmi2SetInteger", "fmi2DoStep"))
        else:   # the bare ctypes functions; their status is checked inline below
            get_real, set_real, set_int, do_step = (fmu._functions[name] for name in (
                "fmi2GetReal", "fmi2SetReal", "fmi2SetInteger", "fmi2DoStep"))
        n_x = len(self.ports.states)
        # x and u_delayed are read with one fmi2GetReal per step
        outs = self._buffers(self.ports.states + self.ports.delayed_inputs)
        x_view, ud_view = outs.view[:n_x], outs.view[n_x:]
        us = self._buffers(self.ports.inputs)
        mode_var = self.variables.get(self.ports.mode) if self.ports.mode else None
        integer_mode = mode_var is not None and mode_var.type != "Real"
        ms = self._buffers([self.ports.mode] if mode_var else [],
                           ctypes.c_int if integer_mode else ctypes.c_double)
        set_mode = set_int if integer_mode else set_real
        self.log_tail.clear()
        _checked(get_real(comp, outs.vr, outs.n, outs.values), "GetReal")
        controller.reset(t0, x0=x_view.copy(), u_history=u_hist.copy())
        deadline = math.inf if limit is None else time.perf_counter() + limit
        X, U, UD, TAU, P = rec.x, rec.u, rec.ud, rec.tau, rec.p
        isfinite, clock = math.isfinite, time.perf_counter
        has_ud, mode_set = len(ud_view) > 0, None
        out_vr, n_out, out_values = outs.vr, outs.n, outs.values
        u_vr, n_u, u_values, u_view = us.vr, us.n, us.values, us.view
        modes = sigmas.tolist()          # plain ints
        for k in range(n_steps + 1):
            t = t0 + k * h
            rec.t_fail = t
            if (status := get_real(comp, out_vr, n_out, out_values) or 0) > 1:
                _checked(status, "GetReal")
            xk = X[k]
            xk[:] = x_view
            if has_ud:
                UD[k] = ud_view
            rec.rows = k + 1
            sigma = modes[k]
            if ms.n and sigma != mode_set:   # an FMU input keeps its value between steps
                ms.values[0] = sigma
                _checked(set_mode(comp, ms.vr, 1, ms.values),
                         "SetInteger" if integer_mode else "SetReal")
                mode_set = sigma
            u = controller(t, xk, sigma)
            U[k] = u
            TAU[k] = controller.tau
            if record_prediction:
                P[k] = controller.prediction
            u_view[:] = u
            if not (isfinite(sum(out_values)) and isfinite(sum(u_values))):
                return "diverged", _non_finite(xk, U[k], k, t)
            if k == n_steps:
                break
            if (status := set_real(comp, u_vr, n_u, u_values) or 0) > 1:
                _checked(status, "SetReal")
            if (status := do_step(comp, t, h, 1) or 0) > 1:
                _checked(status, "DoStep")
            if clock() > deadline:
                return "timeout", f"wall-clock limit {limit:g} s reached at t = {t + h:g}"
        return "ok", ""

    def _fmi3_calls(self, fmu: FMU3Slave):
        """fmi3GetFloat64, fmi3SetFloat64, fmi3SetInt32, fmi3DoStep called like their FMI 2
        counterparts (a buffer holds whole arrays, so nValues is its length)."""
        get, set_, set_int = (self._raw(fmu, name) for name in (
            "fmi3GetFloat64", "fmi3SetFloat64", "fmi3SetInt32"))
        step = self._raw(fmu, "fmi3DoStep")
        flags = [ctypes.c_bool() for _ in range(3)]
        last = ctypes.c_double()
        refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(last)]

        def sized(func):
            return lambda comp, vr, nvr, values: func(comp, vr, nvr, values,
                                                      len(values) if nvr else 0)

        def do_step(comp, t, h, no_set):
            return step(comp, t, h, bool(no_set), *refs)

        return sized(get), sized(set_), sized(set_int), do_step

    def _attrs(self, controller, h, T, t0, merged, start_values, u_hist, wall) -> dict:
        describe = getattr(controller, "describe", None)
        meta = {"h": h, "T": T, "t0": t0, "fmu": self.fmu_path.name, "fmu_sha256": self.sha256,
                "versions": package_versions(), "start_values": _jsonable(start_values),
                "controller": _jsonable(describe()) if callable(describe)
                else {"name": type(controller).__name__},
                "ports": {"states": list(self.ports.states), "inputs": list(self.ports.inputs),
                          "mode": self.ports.mode,
                          "delayed_inputs": list(self.ports.delayed_inputs)},
                "wall_time_s": wall}
        plant = _plant_from_values(merged, len(self.ports.states), len(self.ports.inputs))
        if plant is not None:
            plant["u_history"] = u_hist.tolist()
            meta["plant"] = plant
            meta["D"] = plant["D"]
        return meta


class _Recording:
    """Preallocated arrays for one run; ``rows`` counts the grid points recorded."""

    def __init__(self, n_steps: int, n: int, m: int):
        rows = n_steps + 1
        self.x = np.full((rows, n), np.nan)
        self.u = np.full((rows, m), np.nan)
        self.ud = np.full((rows, m), np.nan)
        self.tau = np.full(rows, np.nan)
        self.p = np.full((rows, n), np.nan)
        self.rows = 0
        self.t_fail = 0.0

    def result(self, t0, h, sigmas, attrs, status, message) -> SimulationResult:
        r = self.rows
        time_grid = t0 + np.arange(r) * h
        return SimulationResult.from_arrays(time_grid, self.x[:r], self.u[:r], self.ud[:r],
                                            sigmas[:r], self.tau[:r], self.p[:r],
                                            attrs=attrs, status=status, message=message)


def _checked(status, name: str) -> None:
    """Raise FMICallException, as fmpy does, for a status above fmi2Warning (FMI 3: the
    wrappers of :meth:`CoSimulation._fmi3_calls` raise themselves and return None)."""
    if status is not None and status > 1:
        raise FMICallException(function=f"fmi2{name}", status=status)


_BLAS: list = []      # the process's threadpoolctl controller, scanned once


def one_blas_thread():
    """Context that limits the loaded BLAS libraries to one thread (threadpoolctl).

    The controllers' kernels are small; a multithreaded OpenBLAS is much slower on them on
    a loaded machine (``benchmarks/README.md``). The libraries are scanned once per
    process (a scan costs milliseconds); a no-op when every BLAS pool already has one
    thread (``OPENBLAS_NUM_THREADS=1``, the batch workers) or without threadpoolctl.
    """
    import contextlib

    if not _BLAS:
        try:
            from threadpoolctl import ThreadpoolController

            _BLAS.append(ThreadpoolController().select(user_api="blas"))
        except Exception:  # noqa: BLE001 - threadpoolctl missing or failing: leave BLAS be
            _BLAS.append(None)
    blas = _BLAS[0]
    if blas is None or all(lib.num_threads <= 1 for lib in blas.lib_controllers):
        return contextlib.nullcontext()
    return blas.limit(limits=1)


def _non_finite(x, u, k, t) -> str:
    if not np.all(np.isfinite(x)):
        return f"the FMU returned a non-finite state at t = {t:g} (step {k})"
    if not np.all(np.isfinite(u)):
        return f"the controller returned a non-finite control {u.tolist()} at t = {t:g}"
    return ""


def _n_steps(h: float, T: float) -> int:
    if not (h > 0 and T > 0 and math.isfinite(h) and math.isfinite(T)):
        raise ConfigurationError(f"h = {h!r} and T = {T!r} must be finite and > 0")
    n = round(T / h)
    if abs(n * h - T) > 1e-9 * max(T, h):
        raise ConfigurationError(f"T = {T!r} is not a multiple of h = {h!r}")
    return int(n)


def _settable(var) -> bool:
    if var.variability == "constant" or var.causality in ("independent", "calculatedParameter"):
        return False
    if var.causality in ("parameter", "input"):
        return True
    return var.initial in ("exact", "approx")


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, bool) and math.isfinite(float(value))


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) or (
        isinstance(value, float) and value.is_integer())


def _parse_start(var):
    if var.type == "Real":
        return float(var.start)
    if var.type in ("Integer", "Enumeration"):
        return int(var.start)
    if var.type == "Boolean":
        return var.start in (True, "true", "1", 1)
    return var.start


def _jsonable(obj):
    from orchestrator.results import to_jsonable

    return to_jsonable(obj)


def _plant_from_values(values: Mapping[str, object], n: int, m: int) -> dict | None:
    """A, B, D of the swdelay plant from ``A[i,r,c]``, ``B[i,r,c]``, ``D`` values, if any."""
    entries: dict[str, dict[tuple[int, ...], float]] = {"A": {}, "B": {}}
    for name, value in values.items():
        match = _INDEXED.match(name)
        if match and match["base"] in entries:
            idx = tuple(int(i) for i in match["idx"].split(","))
            if len(idx) == 3:
                entries[match["base"]][idx] = float(value)
    if "D" not in values or not entries["A"] or not entries["B"]:
        return None
    p = max(i for i, _, _ in entries["A"])
    A, B = np.zeros((p, n, n)), np.zeros((p, n, m))
    try:
        for (i, r, c), v in entries["A"].items():
            A[i - 1, r - 1, c - 1] = v
        for (i, r, c), v in entries["B"].items():
            B[i - 1, r - 1, c - 1] = v
    except IndexError:
        return None
    return {"A": A.tolist(), "B": B.tolist(), "D": float(values["D"])}
