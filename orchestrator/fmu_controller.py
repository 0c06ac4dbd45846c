"""A controller FMU as a controller of the loop: :class:`FMUController`.

It implements :class:`controllers.protocol.ControllerProtocol`, so
:meth:`orchestrator.cosim.CoSimulation.run` steps the plant FMU and a controller FMU
(``swdelay build-controller-fmu``) through fmpy.  At every grid point t_k it sets the
FMU's inputs ``x`` and ``sigma``, reads ``u``, ``tau`` and ``P`` (the FMU computes u_k
from the inputs just set: u depends directly on x and sigma), then steps it over
[t_k, t_k + h], in the dependency order of the timing contract (docs/architecture.md).
"""

from __future__ import annotations

import ctypes
import logging
import re
import weakref
from collections import deque
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from orchestrator.fmi_glue import LOG_ROUTES, instance_name, shared_callbacks
from swdelay.errors import ConfigurationError, DimensionError, FMUError

LOGGER = logging.getLogger("swdelay.fmu")
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_ELEMENT = re.compile(r"^(?P<base>[A-Za-z_]\w*)\[(?P<idx>[\d,]+)\]$")


def _indexed(variables, base: str) -> list[str]:
    names = [v for v in variables if (m := _ELEMENT.match(v)) and m["base"] == base]
    return sorted(names, key=lambda v: tuple(int(i) for i in _ELEMENT.match(v)["idx"]
                                            .split(",")))


class FMUController:
    """A controller FMU of swdelay stepped as a loop controller.

    Parameters
    ----------
    path : path
        The ``.fmu`` (FMI 2.0 Co-Simulation, inputs ``x[i]``, ``sigma``, outputs ``u[j]``,
        ``tau``, ``P[i]``), e.g. from :func:`fmus.controller.fmu.build_controller_fmu`.
    parameters : mapping, optional
        Values for the FMU's parameters, by FMI 2 scalar name (``"K[1,1,2]"``) or whole
        arrays by base name (``{"K": array of shape (p, m, n)}``); the rest keep their
        start values.  ``u_history`` given to :meth:`reset` overrides the parameter.

    Raises
    ------
    ConfigurationError
        If the file is not such an FMU, or a parameter is unknown or has a bad value.
    """

    def __init__(self, path, parameters: Mapping[str, object] | None = None):
        self.path = Path(path)
        if not self.path.is_file():
            raise ConfigurationError(f"controller FMU {str(self.path)!r} does not exist")
        try:
            md = read_model_description(str(self.path))
        except Exception as exc:  # fmpy raises ValidationError, BadZipFile, KeyError, ...
            raise ConfigurationError(f"{self.path.name}: cannot read the model description: "
                                     f"{exc}") from exc
        if md.coSimulation is None or not md.fmiVersion.startswith("2."):
            raise ConfigurationError(f"{self.path.name}: not an FMI 2.0 Co-Simulation FMU")
        self.model_description = md
        self.variables = {v.name: v for v in md.modelVariables}
        self._x = _indexed(self.variables, "x")
        self._u = _indexed(self.variables, "u")
        self._P = _indexed(self.variables, "P")
        missing = [name for name, group in (("x[i]", self._x), ("u[j]", self._u),
                                            ("P[i]", self._P)) if not group]
        missing += [name for name in ("sigma", "tau", "h") if name not in self.variables]
        if missing:
            raise ConfigurationError(f"{self.path.name}: not a swdelay controller FMU (no "
                                     f"{', '.join(missing)})")
        self.n_states, self.n_inputs = len(self._x), len(self._u)
        sigma = self.variables["sigma"]
        self.n_modes = int(sigma.max) if sigma.max is not None else None
        self._values = {v.name: v.start for v in md.modelVariables
                        if v.causality == "parameter"}
        self._values.update(self._expand(parameters or {}))
        self.h = float(self._values["h"])
        self.delay = float(self._values.get("delay", 0.0))
        self.name = md.modelName
        self.tau = 0.0
        self._prediction = np.zeros(self.n_states)
        vr = {name: v.valueReference for name, v in self.variables.items()}
        self._vr_x = (ctypes.c_uint * self.n_states)(*(vr[v] for v in self._x))
        self._vr_out = (ctypes.c_uint * (self.n_inputs + 1 + self.n_states))(
            *(vr[v] for v in self._u), vr["tau"], *(vr[v] for v in self._P))
        self._vr_sigma = (ctypes.c_uint * 1)(vr["sigma"])
        self._xbuf = (ctypes.c_double * self.n_states)()
        self._outbuf = (ctypes.c_double * len(self._vr_out))()
        self._sbuf = (ctypes.c_int * 1)()
        self.log_tail: deque[str] = deque(maxlen=50)
        self._instance_name = instance_name("swdelay-ctrl")
        LOG_ROUTES[self._instance_name.encode()] = weakref.ref(self)
        self._unzipdir: str | None = None
        self._fmu: FMU2Slave | None = None
        self._instantiated = False
        self._t = 0.0

    # -- parameters -------------------------------------------------------------------

    def _expand(self, parameters: Mapping[str, object]) -> dict[str, object]:
        out: dict[str, object] = {}
        for key, value in parameters.items():
            var = self.variables.get(key)
            if var is not None:
                if var.causality != "parameter":
                    raise ConfigurationError(f"parameter {key!r}: {var.causality}, not a "
                                             "parameter")
                out[key] = self._checked(key, var.type, value)
                continue
            names = _indexed(self.variables, key)
            if not names or self.variables[names[0]].causality != "parameter":
                raise ConfigurationError(f"parameter {key!r}: no such parameter in "
                                         f"{self.path.name}")
            flat = np.asarray(value, dtype=object).reshape(-1)
            if flat.size != len(names):
                raise DimensionError(f"parameter {key!r}: {flat.size} values; expected "
                                     f"{len(names)}")
            for name, item in zip(names, flat):
                out[name] = self._checked(name, self.variables[name].type, item)
        return out

    @staticmethod
    def _checked(name: str, type_: str, value):
        if isinstance(value, (bool, np.bool_)):
            raise ConfigurationError(f"parameter {name!r}: expected a number, got {value!r}")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ConfigurationError(f"parameter {name!r}: expected a number, got "
                                     f"{value!r}") from None
        if type_ == "Integer":
            if not number.is_integer():
                raise ConfigurationError(f"parameter {name!r}: expected an integer, got "
                                         f"{value!r}")
            return int(number)
        return number

    def describe(self) -> dict:
        """The FMU and its parameter values (for result metadata)."""
        return {"name": self.name, "class": type(self).__name__, "engine": "fmu",
                "fmu": str(self.path), "guid": self.model_description.guid,
                "n_states": self.n_states, "n_inputs": self.n_inputs, "n_modes": self.n_modes,
                "h": self.h, "delay": self.delay, "parameters": dict(self._values)}

    # -- the controller protocol ------------------------------------------------------

    def _log(self, status: int, category: str, text: str) -> None:
        self.log_tail.append(f"[{_STATUS[status] if 0 <= status < 6 else status}] {text}")
        LOGGER.log(logging.ERROR if status >= 3 else logging.DEBUG, "%s [%s] %s",
                   self.path.stem, category, text)

    def _failure(self, exc: Exception) -> FMUError:
        tail = "; ".join(line for line in self.log_tail if line.startswith("[Error]"))
        return FMUError(f"{self.path.name}: {exc}" + (f": {tail}" if tail else ""))

    def reset(self, t0: float = 0.0, x0=None, u_history=None) -> None:
        """Set the parameters, initialize the FMU at ``t0`` with ``u_history``.

        Raises
        ------
        FMUError
            If the FMU refuses a parameter (its logged message is in the error).
        """
        values = dict(self._values)
        if u_history is not None and "u_history[1]" in self.variables:
            uh = np.broadcast_to(np.asarray(u_history, dtype=float).reshape(-1),
                                 (self.n_inputs,))
            values.update({f"u_history[{j + 1}]": float(v) for j, v in enumerate(uh)})
        self.log_tail.clear()
        try:
            fmu = self._instance()
            reals = {k: v for k, v in values.items() if self.variables[k].type == "Real"}
            ints = {k: v for k, v in values.items() if self.variables[k].type == "Integer"}
            fmu.setReal([self.variables[k].valueReference for k in reals],
                        [float(v) for v in reals.values()])
            fmu.setInteger([self.variables[k].valueReference for k in ints],
                           [int(v) for v in ints.values()])
            fmu.setupExperiment(startTime=float(t0))
            fmu.enterInitializationMode()
            if x0 is not None:
                fmu.setReal(list(self._vr_x), [float(v) for v in np.reshape(x0, -1)])
            fmu.exitInitializationMode()
        except FMICallException as exc:
            self._instantiated = False
            raise self._failure(exc) from None
        self._t = float(t0)
        self.tau = 0.0
        self._prediction = np.zeros(self.n_states)

    def _instance(self) -> FMU2Slave:
        if self._fmu is not None and self._instantiated:
            self._fmu.reset()
            return self._fmu
        if self._fmu is not None:
            self._fmu.freeInstance()
        if self._unzipdir is None:
            self._unzipdir = extract(str(self.path))
        md = self.model_description
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=self._instance_name)
        self._fmu.instantiate(callbacks=shared_callbacks())
        self._instantiated = True
        return self._fmu

    def __call__(self, t: float, x, sigma: int) -> np.ndarray:
        """u_k for grid point ``t``: set x and sigma, read u, tau, P, step over h."""
        fmu = self._fmu
        if fmu is None:
            raise ConfigurationError("FMUController: call reset() before the first step")
        xs = np.asarray(x, dtype=float).reshape(-1)
        if xs.shape != (self.n_states,):
            raise DimensionError(f"x at t = {t!r}: shape {np.shape(x)}; expected "
                                 f"({self.n_states},)")
        self._xbuf[:] = xs
        self._sbuf[0] = int(sigma)
        try:
            fmu.fmi2SetReal(fmu.component, self._vr_x, self.n_states, self._xbuf)
            fmu.fmi2SetInteger(fmu.component, self._vr_sigma, 1, self._sbuf)
            fmu.fmi2GetReal(fmu.component, self._vr_out, len(self._vr_out), self._outbuf)
            fmu.fmi2DoStep(fmu.component, float(t), self.h, 1)
        except FMICallException as exc:
            self._instantiated = False
            raise self._failure(exc) from None
        out = np.frombuffer(self._outbuf, dtype=np.float64)
        m = self.n_inputs
        self.tau = float(out[m])
        self._prediction = out[m + 1:].copy()
        return out[:m].copy()

    @property
    def prediction(self) -> np.ndarray:
        """The FMU's output P at the last call: the prediction of x(t_k + D_c)."""
        return self._prediction.copy()

    def close(self) -> None:
        """Free the FMU instance."""
        if self._fmu is not None:
            try:
                self._fmu.terminate()
            except FMICallException:
                pass
            try:
                self._fmu.freeInstance()
            except (FMICallException, OSError):
                pass
        self._fmu, self._instantiated = None, False

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass
