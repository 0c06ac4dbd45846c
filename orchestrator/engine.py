"""The compiled engine: the whole closed loop of a run in one C call (``fmus/loop/loop.c``).

:meth:`orchestrator.cosim.CoSimulation.run` with ``engine="compiled"`` instantiates and
initializes the plant FMU exactly as the Python loop does (fmpy, the same start values),
then hands the FMU's own FMI functions and the controller core's step function
(:class:`fmus.controller.CompiledController`, the C twin of a swdelay predictor) to
``swd_loop_run``, which steps grid points t_k = t0 + k h with the timing contract of
``docs/architecture.md`` -- read x, set sigma, controller step, set u, doStep -- and writes
x, u, u_delayed, tau and the prediction straight into the recording's NumPy arrays.
There is no Python call per step.

``engine="python"`` (the default) stays the reference: it runs any controller object.
The compiled engine runs the controllers the C core implements (U1, U2, exact,
state-feedback, single-mode, from :mod:`controllers` or already compiled) on FMI 2
FMUs; anything else is refused with a one-line :class:`ConfigurationError`.
"""

from __future__ import annotations

import ctypes
import functools

import numpy as np
from fmpy.fmi1 import FMICallException

from fmus.loop.abi import Loop
from orchestrator.fmi_glue import address, fmi_loop
from orchestrator.recording import non_finite_message
from swdelay.constants import ENGINES
from swdelay.errors import ConfigurationError, DimensionError

#: The loop engines of :meth:`CoSimulation.run`, :func:`orchestrator.simulate.simulate` and
#: ``swdelay simulate --engine``; the first is the default.
#: Modules whose controllers have a C twin (their ``describe()`` names the kind).
_TWINNABLE = ("controllers.predictors", "controllers.exact")

_vp = ctypes.c_void_p
_OK, _NONFINITE, _FMU, _CONTROLLER, _TIMEOUT, _SIZE = range(6)
_MSG = 1024
#: How every refusal of the compiled engine ends, in the spelling of both the command line
#: and the Python API.
USE_PYTHON = "run it with the python engine (--engine python, engine='python')"


def check_engine(engine) -> str:
    """Return ``engine`` if it is one of :data:`ENGINES`, else raise ConfigurationError."""
    if engine not in ENGINES:
        raise ConfigurationError(f"engine: {engine!r} is not one of {', '.join(ENGINES)}")
    return engine


@functools.cache
def _library() -> ctypes.CDLL:
    from fmus.loop import library_path

    lib = ctypes.CDLL(str(library_path()))
    lib.swd_loop_run.argtypes = [ctypes.POINTER(Loop), ctypes.c_double, ctypes.c_double,
                                 ctypes.c_int64, _vp, _vp, _vp, _vp, _vp, _vp,
                                 ctypes.c_double, ctypes.POINTER(ctypes.c_int64),
                                 ctypes.POINTER(ctypes.c_int64), ctypes.c_char_p,
                                 ctypes.c_size_t]
    lib.swd_loop_run.restype = ctypes.c_int
    return lib


def compiled_twin(controller, **options):
    """The :class:`fmus.controller.CompiledController` that steps like ``controller``.

    A compiled controller is returned as it is; a controller of :mod:`controllers`
    (U1, U2, exact, state-feedback, single-mode) is mirrored from its ``describe()``.

    Parameters
    ----------
    controller : object
    **options
        For a mirrored controller, passed on to
        :meth:`fmus.controller.CompiledController.like` (``direct_max``: the core's choice
        of direct and running window sums by default).

    Raises
    ------
    ConfigurationError
        One line naming the controller when it has no C twin (e.g. a third-party Python
        controller): such controllers run with ``engine="python"``.
    """
    from fmus.controller import CompiledController

    if isinstance(controller, CompiledController):
        return controller
    cls = type(controller)
    problem = twin_problem(cls)
    if problem is not None:
        raise ConfigurationError(problem)
    d = controller.describe()
    # the Python controller's zero-order holds, so that both step the same coefficients;
    # the core's own direct/running choice of window sums (CTRL_DIRECT_SIZE, core.h)
    return CompiledController.like(d, zoh=_zoh_of(cls.__module__, d), **options)


def twin_problem(cls: type, label: str | None = None) -> str | None:
    """Why a controller of class ``cls`` has no compiled twin (one line), or None.

    The C core mirrors the laws of swdelay's own predictor modules whose ``name`` is one
    of its kinds (:data:`fmus.controller.KINDS`); any other class, a subclass or a
    third-party law included, runs only in the Python loop. Decided from the class, so
    that a batch can refuse such specs before building anything; ``label`` (a registered
    name) is named in the message too.
    """
    from fmus.controller import KINDS

    if cls.__module__ in _TWINNABLE and getattr(cls, "name", None) in KINDS:
        return None
    who = f"{cls.__module__}.{cls.__qualname__}"
    if label is not None:
        who = f"{label!r} ({who})"
    return (f"engine='compiled': controller {who} has no compiled twin (the C core runs "
            f"{', '.join(KINDS)} of swdelay's controllers); {USE_PYTHON}")


def _zoh_of(module: str, d: dict) -> dict:
    """The zero-order holds the Python controller built its tables from (its module's
    ``zoh``, i.e. :func:`swdelay.linalg.zoh`), for the C twin to build the same tables."""
    import sys

    zoh = sys.modules[module].zoh
    A, B, h = np.asarray(d["A"], float), np.asarray(d["B"], float), float(d["h"])
    pairs = [zoh(A[i], B[i], h) for i in range(A.shape[0])]
    out = {"E": np.array([e for e, _ in pairs]), "G": np.array([g for _, g in pairs])}
    if d.get("A_bar") is not None and d.get("B_bar") is not None:
        out["E_bar"], out["G_bar"] = zoh(np.asarray(d["A_bar"], float),
                                         np.asarray(d["B_bar"], float), h)
    return out


def check_compiled(sim) -> None:
    """Raise ConfigurationError (one line) if ``sim`` cannot run on the compiled engine."""
    if sim.fmi_version != 2:
        raise ConfigurationError(f"engine='compiled' drives FMI 2 FMUs; {sim.fmu_path.name} "
                                 f"is FMI {sim.fmi_version}: {USE_PYTHON}")
    if sim.fmi_call_logger is not None:
        raise ConfigurationError("engine='compiled' cannot trace FMI calls "
                                 f"(fmi_call_logger): {USE_PYTHON}")
    n_ud, m = len(sim.ports.delayed_inputs), len(sim.ports.inputs)
    if n_ud not in (0, m):
        raise DimensionError(f"engine='compiled': {n_ud} delayed inputs for {m} inputs")


def compiled_steps(sim, fmu, controller, sigmas, h, t0, n_steps, u_hist, limit, rec,
                   record_prediction: bool = True):
    """Run the whole loop of :meth:`CoSimulation._steps` in C; same statuses, same rows.

    ``controller`` is a :class:`fmus.controller.CompiledController`. A failed FMI call
    raises :class:`fmpy.fmi1.FMICallException` as in the Python loop (the caller reports
    it with the FMU's log); a step the controller core refuses raises ConfigurationError.
    """
    funcs = fmu._functions
    ports = sim.ports
    outs = sim._buffers(ports.states + ports.delayed_inputs)
    us = sim._buffers(ports.inputs)
    mode_var = sim.variables.get(ports.mode) if ports.mode else None
    n_x = len(ports.states)
    status = funcs["fmi2GetReal"](fmu.component, outs.vr, outs.n, outs.values)
    if status > 1:
        raise FMICallException(function="fmi2GetReal", status=status)
    controller.reset(t0, x0=outs.view[:n_x].copy(), u_history=u_hist.copy())
    lib, clib = _library(), controller._lib
    loop = fmi_loop(fmu, ctypes.addressof(outs.vr), n_x, outs.n - n_x,
                    ctypes.addressof(us.vr), us.n,
                    sigma_vr=mode_var.valueReference if mode_var is not None else 0,
                    has_sigma=int(mode_var is not None),
                    sigma_is_real=int(mode_var is not None and mode_var.type == "Real"),
                    ctrl=controller._handle, ctrl_step=address(clib.ctrl_step),
                    ctrl_tau=address(clib.ctrl_tau),
                    ctrl_prediction=address(clib.ctrl_prediction))
    sig = np.ascontiguousarray(sigmas, dtype=np.int32)
    rows, fail_k = ctypes.c_int64(), ctypes.c_int64()
    msg = ctypes.create_string_buffer(_MSG)
    code = lib.swd_loop_run(ctypes.byref(loop), t0, h, n_steps, sig.ctypes.data,
                            rec.x.ctypes.data, rec.u.ctypes.data, rec.ud.ctypes.data,
                            rec.p.ctypes.data if record_prediction else None,
                            rec.tau.ctypes.data, 0.0 if limit is None else float(limit),
                            ctypes.byref(rows), ctypes.byref(fail_k), msg, _MSG)
    k = int(fail_k.value)
    rec.rows, rec.t_fail = int(rows.value), t0 + k * h
    text = msg.value.decode("utf-8", "replace")
    if code == _OK:
        return "ok", ""
    if code == _NONFINITE:
        return "diverged", non_finite_message(rec.x[k], rec.u[k], k, rec.t_fail, rec.ud[k])
    if code == _TIMEOUT:
        return "timeout", f"wall-clock limit {limit:g} s reached at t = {rec.t_fail:g}"
    if code == _FMU:
        function, _, rest = text.partition(" failed with status ")
        raise FMICallException(function=function, status=int(rest or 3))
    if code == _CONTROLLER:
        raise ConfigurationError(text)
    raise DimensionError(text)
