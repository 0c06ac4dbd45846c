"""The closed-loop co-simulation master: one FMI 2 or FMI 3 Co-Simulation FMU, one controller.

:class:`CoSimulation` drives the FMU through :class:`fmpy.fmi2.FMU2Slave` (FMI 3:
:class:`fmpy.fmi3.FMU3Slave`, its arrays seen element by element as ``x[1]``, ``A[1,2,1]``
so that ports and start values have the same names) and follows the
timing contract of ``docs/architecture.md``: on the grid t_k = t0 + k h (integer k) it
(1) reads x(t_k), (2) sets sigma(t_k), (3) calls the controller, (4) sets u = u_k and
(5) calls doStep(t_k, h). The FMU is extracted once and one instance is reused across runs
(``fmi2Reset``); the FMU's log goes to the :mod:`logging` logger ``"swdelay.fmu"``.

Around it: :mod:`orchestrator.ports` (which variables are x, u, sigma, u_delayed),
:mod:`orchestrator.fmu_values` (start values), :mod:`orchestrator.fmi_glue` (fmpy
callbacks, log routing, FMI 3 elements, the loop's FMI calls on addresses) and
:mod:`orchestrator.environment` (library versions, BLAS threads).
"""

from __future__ import annotations

import ctypes
import json
import logging
import math
import numbers
import shutil
import time
import weakref
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from controllers.base import Controller
from orchestrator import fmu_values
from orchestrator.environment import one_blas_thread, package_versions
from orchestrator.fmi_glue import (
    ADVANCE_CALLS,
    ADVANCE_NONFINITE,
    ADVANCE_TIMEOUT,
    CALL_NAMES,
    FMU_LOGGER,
    LEVELS,
    LOG_ROUTES,
    STATUS,
    Buffers,
    checked,
    elements,
    finite_row,
    instance_name,
    loop_advance,
    loop_calls,
    shared_callbacks,
)
from orchestrator.ports import PortMap, resolve_ports, whole_arrays
from orchestrator.recording import Recording, non_finite_message
from orchestrator.results import SimulationResult
from orchestrator.store import sha256_file
from swdelay.errors import ConfigurationError, DimensionError, FMUError

#: Earlier names of :data:`orchestrator.fmi_glue.LOG_ROUTES` and
#: :func:`orchestrator.fmi_glue.shared_callbacks`, still imported from here by tests.
_LOG_ROUTES, _shared_callbacks = LOG_ROUTES, shared_callbacks

__all__ = ["CoSimulation", "PortMap", "one_blas_thread", "package_versions", "sha256_file",
           "FMU_LOGGER"]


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
        self.timeout = _wall_limit(timeout, "timeout")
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
        self.variables = (elements(md) if self.fmi_version == 3
                          else {v.name: v for v in md.modelVariables})
        self.ports = self._resolve_ports(ports or PortMap())
        self.sha256 = sha256_file(self.fmu_path)
        self._unzipdir: str | None = None
        self._fmu: FMU2Slave | None = None
        self._state = "closed"        # closed | fresh | used | broken
        self.log_tail: deque[str] = deque(maxlen=50)
        self._instance_name = instance_name()
        LOG_ROUTES[self._instance_name.encode()] = weakref.ref(self)
        self._callbacks = shared_callbacks()
        self._setups: dict[tuple, _StartSetup] = {}

    # -- setup ------------------------------------------------------------------------

    def _resolve_ports(self, ports: PortMap) -> PortMap:
        return resolve_ports(self.variables, self.fmu_path.name, self.fmi_version, ports)

    def _log(self, status: int, category: str, text: str) -> None:
        """Keep the FMU's message for error reports and forward it to ``swdelay.fmu``."""
        self.log_tail.append(f"[{STATUS[status] if 0 <= status < 6 else status}] {text}")
        FMU_LOGGER.log(LEVELS.get(status, logging.ERROR), "%s [%s] %s",
                       self.fmu_path.stem, category, text)

    def _buffers(self, names, ctype=ctypes.c_double) -> Buffers:
        if self.fmi_version == 3:
            return Buffers(whole_arrays(self.variables, names), ctype, size=len(names))
        return Buffers([self.variables[v].valueReference for v in names], ctype)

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
        fmu_values.check_start_values(self.variables, self.fmu_path.name, start_values)

    def _apply_start_values(self, fmu, start_values: Mapping[str, object]) -> None:
        fmu_values.apply_start_values(fmu, self.variables, self.fmi_version, start_values)

    def default_start_values(self) -> dict[str, object]:
        """Start values declared in the model description (parameters and inputs)."""
        return fmu_values.default_start_values(self.variables)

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
            sigma(t); its instants must lie on the grid t0 + k h (error naming them
            otherwise). Another object works if it has ``modes`` and
            ``modes_on_grid(h, n_steps)`` (and ``t0`` as a third argument, passed for a
            run from t0 != 0).
        h, T : float
            Communication step and horizon; T must be a multiple of h.
        start_values : mapping, optional
            FMI variable name -> value, checked against the model description first.
        u_history : array_like, optional
            The constant input on [-D, 0) given to the controller (default: the FMU's
            ``u_history[i]`` start values, else zeros).
        timeout : float, optional
            Wall-clock limit in seconds, finite and > 0 (default: the constructor's; None
            there: no limit). The Python loop reads the clock at every step, the compiled
            engine after the first step and then every 1024 steps (a fraction of a
            millisecond at the paper's sizes), so a run that hits the limit later than
            that stops a little later there.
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
        limit = self.timeout if timeout is None else _wall_limit(timeout, "timeout")
        if not (isinstance(t0, numbers.Real) and math.isfinite(t0)) or isinstance(t0, bool):
            raise ConfigurationError(f"t0: {t0!r} is not a finite number")
        setup = self._start_setup(start_values)
        n_steps = _n_steps(h, T)
        sigmas = self._check_loop(controller, signal, h, n_steps, t0)
        stepper = controller
        if check_engine(engine) == "compiled":
            check_compiled(self)
            stepper = compiled_twin(controller)
        merged = setup.merged
        u_hist = self._u_history(u_history, merged)
        rec = Recording(n_steps, len(self.ports.states), len(self.ports.inputs),
                         len(self.ports.delayed_inputs), interleaved=engine != "compiled")
        wall = time.perf_counter()
        with one_blas_thread():
            status, message = self._run_loop(stepper, sigmas, h, t0, n_steps, start_values,
                                             u_hist, limit, rec, engine,
                                             record_prediction)
        wall = time.perf_counter() - wall
        meta = self._attrs(controller, h, T, t0, setup, u_hist, wall,
                           describe="controller" not in (attrs or {}))
        meta["engine"] = engine
        meta.update(attrs or {})
        return rec.result(t0, h, sigmas, meta, status, message)

    def _start_setup(self, start_values: dict) -> _StartSetup:
        """The checked start values of a run and what its attrs derive from them.

        Checked once per distinct set of start values in this instance (the checks and
        the derived values depend only on them and the model description): a batch
        worker runs every sample of a scenario with the same start values.
        """
        try:
            key = tuple((k, type(v), v) for k, v in start_values.items())
            hash(key)
        except TypeError:                  # an unhashable value (an array): no cache
            key = None
        cached = self._setups.get(key) if key is not None else None
        if cached is not None:
            return cached
        self.check_start_values(start_values)
        merged = {**self.default_start_values(), **start_values}
        plant = fmu_values.plant_from_values(merged, len(self.ports.states),
                                             len(self.ports.inputs))
        setup = _StartSetup(merged, json.dumps(_jsonable(start_values)),
                            None if plant is None else json.dumps(plant))
        if key is not None:
            if len(self._setups) >= 64:
                self._setups.clear()
            self._setups[key] = setup
        return setup

    def _check_loop(self, controller, signal, h, n_steps, t0=0.0) -> np.ndarray:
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
        # t0 only when it is not 0: a duck-typed signal may take just (h, n_steps)
        grid = (signal.modes_on_grid(h, n_steps) if t0 == 0
                else signal.modes_on_grid(h, n_steps, t0))
        return _integer_modes(grid, n_steps)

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

    def _steps(self, fmu, controller, sigmas, h, t0, n_steps, u_hist, limit, rec,
               record_prediction=True):
        """The loop of the timing contract, with the FMU reading and writing the recording.

        ``fmi2GetReal`` writes x(t_k) and u_delayed(t_k) straight into row k of the
        recording, ``fmi2SetReal`` reads u_k from it, ``fmi2SetInteger`` runs only when
        sigma changes (an FMU input keeps its value); the calls are the FMU's own
        functions on addresses (:func:`orchestrator.fmi_glue.loop_calls`). Between two
        controller calls, the finiteness check of row k, set u_k, ``fmi2DoStep(t_k,
        h)``, the wall-clock check and the read of row k + 1 are one call of the grid
        index (:func:`orchestrator.fmi_glue.loop_advance`). Statuses are checked here
        (above Warning raises ``FMICallException``, as fmpy does, naming the call).
        A :class:`controllers.base.Controller` that keeps ``__call__`` and
        ``prediction`` is stepped by ``loop_call`` / ``loop_prediction`` (the same
        numbers, without re-checking what the loop guarantees); any other controller by
        its public protocol. Row k is checked for finiteness after the controller call:
        a non-finite u_delayed or u_k, or a non-finite x that the controller accepted,
        stops the run at step k with status ``"diverged"`` (swdelay's controllers refuse
        a non-finite x with a ConfigurationError naming it and t).
        """
        ports = self.ports
        outs = self._buffers(ports.states + ports.delayed_inputs)
        us = self._buffers(ports.inputs)
        mode_var = self.variables.get(ports.mode) if ports.mode else None
        integer_mode = mode_var is not None and mode_var.type != "Real"
        ms = self._buffers([ports.mode] if mode_var else [],
                           ctypes.c_int if integer_mode else ctypes.c_double)
        out_vr, u_vr, mode_vr = (ctypes.addressof(b.vr) for b in (outs, us, ms))
        calls = loop_calls(fmu, self.fmi_version, self.fmi_call_logger is not None,
                           {out_vr: outs.size, u_vr: us.size, mode_vr: ms.size})
        get_real, set_real, set_int, _, comp = calls
        set_mode = set_int if integer_mode else set_real
        names = CALL_NAMES[self.fmi_version]
        get_name = names.get_real
        mode_name = names.set_int if integer_mode else names.set_real
        mode_values, mode_address = ms.values, ctypes.addressof(ms.values)
        X, U, TAU, P, block = rec.x, rec.u, rec.tau, rec.p, rec.block
        base = block.ctypes.data
        n_out, n_u, has_mode = outs.n, us.n, ms.n > 0
        advance_names = ADVANCE_CALLS[self.fmi_version]
        self.log_tail.clear()
        checked(get_real(comp, out_vr, n_out, base), get_name)
        controller.reset(t0, x0=X[0].copy(), u_history=u_hist.copy())
        fast = _takes_loop_entry(controller, sigmas, h)
        call, prediction = ((controller.loop_call, controller.loop_prediction) if fast
                            else (None, None))
        # x(t_k) as a list of floats for a law that steps on them (no array, no copy)
        x_floats = fast and controller.loop_takes_floats
        # such a law returns u_k as a list of m floats: one input is one scalar store
        one_float = x_floats and n_u == 1
        n_x = len(ports.states)
        # scalar stores through memoryviews cost a fifth of NumPy's item assignment
        cells, taus = memoryview(block.reshape(-1)), memoryview(TAU)
        p_cells = memoryview(P.reshape(-1))
        width, u_cell = block.shape[1], (U.ctypes.data - base) // block.itemsize
        # the wall-clock limit starts here
        traffic = loop_advance(fmu, calls, self.fmi_version, self.fmi_call_logger is not None,
                               out_vr, n_out, len(ports.states), u_vr, n_u, block, u_cell,
                               t0, h, limit)
        advance, handle = traffic.call, traffic.handle
        modes, mode_set = sigmas.tolist(), None
        k = rows = 0
        try:
            # x(t_0) is read again at k = 0, the call sequence of the compiled engine
            checked(get_real(comp, out_vr, n_out, base), get_name)
            for k in range(n_steps + 1):
                rows = k + 1
                sigma = modes[k]
                if has_mode and sigma != mode_set:
                    mode_values[0] = sigma
                    if (status := set_mode(comp, mode_vr, 1, mode_address)) > 1:
                        checked(status, mode_name)
                    mode_set = sigma
                row = k * width
                xk = cells[row:row + n_x].tolist() if x_floats else X[k]
                if fast:
                    u, tau = call(k, xk, sigma), controller.tau
                    # one float from the float path, else the public call's conversion
                    # and NumPy's store (the same checks and coercions)
                    if one_float and type(u) is list:
                        cells[row + u_cell] = u[0]
                    else:
                        U[k] = u if type(u) is np.ndarray else np.array(u, dtype=float)
                    if type(tau) is float:
                        taus[k] = tau
                    else:
                        TAU[k] = tau
                    if record_prediction:
                        p = prediction()
                        if x_floats and type(p) is list and len(p) == n_x:
                            at = k * n_x
                            for v in p:     # the law's own floats: scalar stores
                                p_cells[at] = v
                                at += 1
                        else:
                            P[k] = p
                else:
                    U[k] = controller(t0 + k * h, xk, sigma)
                    TAU[k] = controller.tau
                    if record_prediction:
                        P[k] = controller.prediction
                if k < n_steps:
                    # row k finite, u_k from it, the step from t_k, the clock, x(t_{k+1})
                    # and u_delayed into row k + 1
                    if status := advance(handle, k):
                        if status == ADVANCE_NONFINITE:
                            return "diverged", non_finite_message(xk, U[k], k, t0 + k * h,
                                                           rec.ud[k])
                        if status == ADVANCE_TIMEOUT:
                            return "timeout", (f"wall-clock limit {limit:g} s reached at "
                                               f"t = {t0 + k * h + h:g}")
                        if status >> 8 == 3:         # the read of t_{k+1} failed
                            k += 1
                        checked(status & 255, advance_names[status >> 8])
                elif not finite_row(block[k].tolist()):
                    return "diverged", non_finite_message(xk, U[k], k, t0 + k * h, rec.ud[k])
        finally:
            rec.rows, rec.t_fail = rows, t0 + k * h
        return "ok", ""

    def _attrs(self, controller, h, T, t0, setup, u_hist, wall, describe=True) -> dict:
        """The run's attrs; ``describe=False`` when the caller's attrs replace
        ``"controller"`` (its key keeps its place, a placeholder until then)."""
        law = getattr(controller, "describe", None) if describe else None
        meta = {"h": h, "T": T, "t0": t0, "fmu": self.fmu_path.name, "fmu_sha256": self.sha256,
                "versions": package_versions(), "start_values": json.loads(setup.start_values),
                "controller": None if not describe else _jsonable(law()) if callable(law)
                else {"name": type(controller).__name__},
                "ports": {"states": list(self.ports.states), "inputs": list(self.ports.inputs),
                          "mode": self.ports.mode,
                          "delayed_inputs": list(self.ports.delayed_inputs)},
                "wall_time_s": wall}
        plant = None if setup.plant is None else json.loads(setup.plant)
        if plant is not None:
            plant["u_history"] = u_hist.tolist()
            meta["plant"] = plant
            meta["D"] = plant["D"]
        return meta


@dataclass(frozen=True)
class _StartSetup:
    """Checked start values: merged with the defaults, and as JSON text for the attrs
    (``start_values`` and the ``plant`` read from them), decoded afresh for each run."""

    merged: dict
    start_values: str
    plant: str | None


def _integer_modes(sigmas, n_steps: int) -> np.ndarray:
    """The grid's modes as int64 (a duck-typed signal may give integral floats); a mode
    that is not an integer >= 1, or other than one mode per grid point 0..n_steps, is a
    ConfigurationError naming it."""
    sigmas = np.asarray(sigmas)
    if sigmas.shape != (n_steps + 1,):
        raise ConfigurationError(f"signal: modes_on_grid gave shape {sigmas.shape} for the "
                                 f"{n_steps + 1} grid points")
    if sigmas.dtype.kind not in "iu":
        as_int = np.zeros(sigmas.shape, dtype=np.int64)
        try:
            ok = np.isfinite(sigmas) & (sigmas % 1 == 0)
            as_int[ok] = sigmas[ok]
        except TypeError:
            ok = np.zeros(sigmas.shape, dtype=bool)
        if not ok.all():
            bad = sigmas[~ok].tolist()[0]
            raise ConfigurationError(f"signal: mode {bad!r} on the grid is not an integer")
        sigmas = as_int
    if sigmas.size and int(sigmas.min()) < 1:
        raise ConfigurationError(f"signal: mode {int(sigmas.min())} on the grid; modes are "
                                 "1-based")
    return sigmas


def _takes_loop_entry(controller, sigmas: np.ndarray, h: float) -> bool:
    """Whether the loop steps ``controller`` by ``Controller.loop_call``: a
    :class:`controllers.base.Controller` whose class keeps ``__call__`` and
    ``prediction`` (the entry gives their numbers), on this loop's grid
    (``controller.h == h``), with no grid mode above p; ``sigmas`` are the integer modes
    >= 1 of :func:`_integer_modes`. These are what ``__call__`` would otherwise check at
    every step."""
    return (isinstance(controller, Controller)
            and type(controller).__call__ is Controller.__call__
            and type(controller).prediction is Controller.prediction
            and controller.h == h and int(sigmas.max()) <= controller.n_modes)


def _wall_limit(value, name: str) -> float | None:
    """A wall-clock limit in seconds: None (no limit) or a finite number > 0."""
    if value is None:
        return None
    if (isinstance(value, bool) or not isinstance(value, numbers.Real)
            or not (math.isfinite(value) and value > 0)):
        raise ConfigurationError(f"{name}: {value!r} is not a finite number of seconds > 0 "
                                 f"(None for no limit)")
    return float(value)


def _n_steps(h: float, T: float) -> int:
    if not (h > 0 and T > 0 and math.isfinite(h) and math.isfinite(T)):
        raise ConfigurationError(f"h = {h!r} and T = {T!r} must be finite and > 0")
    n = round(T / h)
    if abs(n * h - T) > 1e-9 * max(T, h):
        raise ConfigurationError(f"T = {T!r} is not a multiple of h = {h!r}")
    return int(n)


def _jsonable(obj):
    from orchestrator.results import to_jsonable

    return to_jsonable(obj)
