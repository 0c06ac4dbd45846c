"""fmpy glue shared by the loops: FMI callbacks and log routing, FMI 3 elements, raw calls.

Everything here sits between :mod:`fmpy` and the loops of :mod:`orchestrator.cosim` and
:mod:`orchestrator.fmu_controller`: the process-wide FMI 2 callbacks whose logger routes
each message to its instance (:data:`LOG_ROUTES`, :func:`shared_callbacks`), unique
instance names (:func:`instance_name`), FMI 3 arrays seen element by element like FMI 2
scalars (:func:`elements`), ctypes value buffers (:class:`Buffers`), and the loop's FMI
calls on plain addresses (:func:`loop_calls`).
"""

from __future__ import annotations

import ctypes
import itertools
import logging
import math
import re
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

if TYPE_CHECKING:
    from fmus.loop.abi import Loop

FMU_LOGGER = logging.getLogger("swdelay.fmu")
LEVELS = {0: logging.DEBUG, 1: logging.WARNING, 2: logging.WARNING, 3: logging.ERROR,
          4: logging.CRITICAL}
STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
INDEXED = re.compile(r"^(?P<base>[A-Za-z_]\w*)\[(?P<idx>[\d,\s]+)\]$")

# fmpy's native logger proxy (fmpy.logging.addLoggerProxy) keeps ONE process-wide pointer
# to the last Python logger it was given, and fmpy's own default callbacks go through it
# too. So the callbacks are created once per process and never freed, and each message is
# routed to its owner by instance name (a per-object callback would leave a dangling
# pointer once that object is collected: a segfault in the next FMU that logs).
#: Instance name (bytes) -> weak reference to the object whose ``_log(status, category,
#: text)`` receives that instance's messages.
LOG_ROUTES: dict[bytes, weakref.ref] = {}
_INSTANCE_NUMBERS = itertools.count(1)
_CALLBACKS: list[fmi2CallbackFunctions] = []


def instance_name(prefix: str = "swdelay") -> str:
    """A process-unique FMI instance name, ``prefix-<number>``."""
    return f"{prefix}-{next(_INSTANCE_NUMBERS)}"


def _route_log(env, instance, status, category, message) -> None:
    text = message.decode("utf-8", "replace") if message else ""
    cat = category.decode("utf-8", "replace") if category else ""
    ref = LOG_ROUTES.get(instance or b"")
    owner = ref() if ref is not None else None
    if owner is not None:
        owner._log(status, cat, text)
    else:
        name = instance.decode("utf-8", "replace") if instance else "?"
        FMU_LOGGER.log(LEVELS.get(status, logging.ERROR), "%s [%s] %s", name, cat, text)


def shared_callbacks() -> fmi2CallbackFunctions:
    """The process-wide FMI 2 callbacks (logger routed by instance name, calloc/free)."""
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


def indexed(names, base: str) -> list[str]:
    """The names ``base[i]`` (one index) among ``names``, in index order."""
    found = []
    for name in names:
        match = INDEXED.match(name)
        if match and match["base"] == base and "," not in match["idx"]:
            found.append((int(match["idx"]), name))
    return [name for _, name in sorted(found)]


class Buffers:
    """ctypes value-reference and value arrays allocated once, with NumPy views.

    ``size`` is the number of values (FMI 3: a value reference of an array takes all
    its elements); by default one per value reference.
    """

    def __init__(self, vrs: Sequence[int], ctype=ctypes.c_double, size: int | None = None):
        self.n = len(vrs)
        size = self.n if size is None else size
        self.size = size
        self.vr = (ctypes.c_uint * max(self.n, 1))(*vrs)
        self.values = (ctype * max(size, 1))()
        self.view = np.ctypeslib.as_array(self.values)[:size]


@dataclass(frozen=True)
class Element:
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


def elements(md) -> dict[str, Element]:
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
            out[name] = Element(name, _FMI3_TYPES.get(var.type, var.type), var.causality,
                                var.variability, var.initial,
                                starts[k] if k < len(starts) else None,
                                var.valueReference, k, size)
    return out


class LoopCalls(NamedTuple):
    """The loop's four FMI calls, on plain integer addresses.

    ``get_real(component, vr, n_vr, values)``, ``set_real`` and ``set_int`` alike
    (``vr`` and ``values`` are addresses), ``do_step(component, t, h, 1)``; each returns
    the FMI status, which the loop checks (:func:`checked`). ``component`` is what the
    loop passes as the first argument: the instance's address for the raw calls, fmpy's
    own handle for its wrappers.
    """

    get_real: object
    set_real: object
    set_int: object
    do_step: object
    component: object


_vp, _int, _double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
#: The raw calls' C types for cffi, every pointer as an integer address (``size_t``, the
#: same register as a pointer in the C calling conventions of every platform FMI runs on).
_FMI2_VALUES = "int (*)(size_t, size_t, size_t, size_t)"
_FMI2_DO_STEP = "int (*)(size_t, double, double, int)"
_FMI3_VALUES = "int (*)(size_t, size_t, size_t, size_t, size_t)"
_FMI3_DO_STEP = "int (*)(size_t, double, double, _Bool, size_t, size_t, size_t, size_t)"


def address(func) -> int:
    """The address of a ctypes function (or any ctypes pointer-like object)."""
    return ctypes.cast(func, _vp).value


def _raw(func, c_type: str):
    """The FMU's function ``func`` (loaded by fmpy) as a cffi function of ``c_type``.

    A cffi call with integer arguments costs about 0.4 us, a ctypes call with
    ``c_void_p`` arguments 0.6-0.8 us (``benchmarks/loop_floor.py``); the loop makes
    three per step.
    """
    import cffi

    global _FFI
    if _FFI is None:
        _FFI = cffi.FFI()
    return _FFI.cast(c_type, address(func))


_FFI = None


def loop_calls(fmu, fmi_version: int, traced: bool, sizes: dict[int, int]) -> LoopCalls:
    """The FMI calls of the loop for ``fmu`` (an fmpy slave), on integer addresses.

    Untraced, they are the functions fmpy loaded from the FMU's library, called through
    cffi with every pointer given as an integer address, so that the loop passes the
    addresses of its recording rows straight to the FMU: no ctypes object is made and no
    value copied per call (fmpy's own wrapper costs a few microseconds per call).
    ``traced`` (an ``fmi_call_logger``) goes through fmpy's wrappers instead, so that
    every call is logged; they raise :class:`fmpy.fmi1.FMICallException` themselves.
    FMI 3 calls take the number of values too: ``sizes`` maps each value-reference
    address the loop uses to its number of values (whole arrays).
    """
    funcs = fmu._functions
    if fmi_version == 2 and not traced:
        return LoopCalls(*(_raw(funcs[name], _FMI2_VALUES) for name in (
            "fmi2GetReal", "fmi2SetReal", "fmi2SetInteger")),
            _raw(funcs["fmi2DoStep"], _FMI2_DO_STEP), _component_address(fmu))
    if fmi_version == 2:
        def traced2(method, ctype):
            def call(c, vr, nvr, address):
                return method(c, (ctypes.c_uint * nvr).from_address(vr), nvr,
                              (ctype * max(sizes[vr], 1)).from_address(address))
            return call

        return LoopCalls(traced2(fmu.fmi2GetReal, _double), traced2(fmu.fmi2SetReal, _double),
                         traced2(fmu.fmi2SetInteger, _int),
                         lambda c, t, h, flag: fmu.fmi2DoStep(c, t, h, flag), fmu.component)
    return _fmi3_calls(fmu, traced, sizes)


def _component_address(fmu) -> int:
    """The instance's address (fmpy keeps it as a ``c_void_p`` or an int)."""
    component = fmu.component
    return int(getattr(component, "value", component) or 0)


def _fmi3_calls(fmu, traced: bool, sizes: dict[int, int]) -> LoopCalls:
    """fmi3GetFloat64, fmi3SetFloat64, fmi3SetInt32, fmi3DoStep called like the FMI 2
    calls (the number of values of a group is ``sizes[vr]``)."""
    flags = [ctypes.c_bool() for _ in range(3)]
    last = ctypes.c_double()
    if traced:
        def values(method, ctype):
            def call(c, vr, nvr, address):
                return method(c, (ctypes.c_uint * nvr).from_address(vr), nvr,
                              (ctype * max(sizes[vr], 1)).from_address(address), sizes[vr])
            return call

        refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(last)]
        return LoopCalls(values(fmu.fmi3GetFloat64, _double),
                         values(fmu.fmi3SetFloat64, _double),
                         values(fmu.fmi3SetInt32, ctypes.c_int32),
                         lambda c, t, h, flag: fmu.fmi3DoStep(c, t, h, bool(flag), *refs),
                         fmu.component)
    funcs = fmu._functions

    def untraced(name):
        func = _raw(funcs[name], _FMI3_VALUES)
        return lambda c, vr, nvr, address: func(c, vr, nvr, address, sizes[vr])

    step = _raw(funcs["fmi3DoStep"], _FMI3_DO_STEP)
    # the flags and lastSuccessfulTime are written by the FMU and never read: kept alive
    # by the closure below
    refs = [ctypes.addressof(f) for f in flags] + [ctypes.addressof(last)]
    return LoopCalls(untraced("fmi3GetFloat64"), untraced("fmi3SetFloat64"),
                     untraced("fmi3SetInt32"),
                     lambda c, t, h, flag, _keep=(flags, last): step(c, t, h, bool(flag), *refs),
                     _component_address(fmu))


#: The names of the loop's four calls (:class:`LoopCalls` order) by FMI version.
CALL_NAMES = {2: LoopCalls("fmi2GetReal", "fmi2SetReal", "fmi2SetInteger", "fmi2DoStep",
                           None),
              3: LoopCalls("fmi3GetFloat64", "fmi3SetFloat64", "fmi3SetInt32", "fmi3DoStep",
                           None)}
#: ``which`` of an advance status ``(which << 8) | status`` -> the FMI call it names.
ADVANCE_CALLS = {version: {1: names.set_real, 2: names.do_step, 3: names.get_real}
                 for version, names in CALL_NAMES.items()}


def finite_row(values: list) -> bool:
    """Whether every float of ``values`` is finite: one sum, confirmed entry by entry
    when it is not finite (a sum of finite values may overflow)."""
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


def fmi_loop(fmu, out_vr: int, n_x: int, n_ud: int, u_vr: int, m: int, **more) -> Loop:
    """The ``swd_loop`` of ``fmus/loop/loop.c`` for ``fmu`` (an untraced FMI 2 fmpy
    slave): its instance and FMI functions, the ``out_vr`` group (x then u_delayed) and
    the ``m`` inputs ``u_vr``; ``more`` sets the mode port and controller fields."""
    from fmus.loop.abi import Loop

    funcs = fmu._functions
    return Loop(component=_component_address(fmu), get_real=address(funcs["fmi2GetReal"]),
                set_real=address(funcs["fmi2SetReal"]),
                set_int=address(funcs["fmi2SetInteger"]),
                do_step=address(funcs["fmi2DoStep"]), out_vr=out_vr, n_x=n_x, n_ud=n_ud,
                u_vr=u_vr, m=m, **more)


#: The advance status of a wall-clock limit reached (after the step, before the read).
ADVANCE_TIMEOUT = 4 << 8
#: The advance status of a non-finite row k (x, u_delayed or u_k; nothing called).
ADVANCE_NONFINITE = 5 << 8


class Advance(NamedTuple):
    """The loop's work between two controller calls, as one function of the grid index.

    ``call(handle, k)`` checks row k of the recording (x, u_delayed, u_k) for
    finiteness, sets u_k from it (the u ports), does the step from t_k = t0 + k h,
    checks the wall clock, then reads x and u_delayed into row k + 1, stopping at the
    first call above Warning. It returns 0, :data:`ADVANCE_NONFINITE`,
    :data:`ADVANCE_TIMEOUT`, or ``(which << 8) | status`` of the failing call (which =
    1, 2, 3 in that order; :data:`ADVANCE_CALLS` names them). ``keep`` must outlive the
    calls.
    """

    call: object
    handle: int
    keep: object


def loop_advance(fmu, calls: LoopCalls, fmi_version: int, traced: bool, out_vr: int,
                 n_out: int, n_x: int, u_vr: int, m: int, block: np.ndarray, u_col: int,
                 t0: float, h: float, limit: float | None) -> Advance:
    """The :class:`Advance` of the loop for ``fmu``, its ``calls`` and its recording.

    ``out_vr`` is the group of ``n_out`` value references that fills a row's first
    columns (x the first ``n_x``), ``u_vr`` the ``m`` inputs read from column ``u_col``
    of ``block`` (C-contiguous, one row per grid point); the wall-clock limit ``limit``
    (seconds, None: none) starts now. Untraced FMI 2, it is ``swd_loop_advance`` of
    ``fmus/loop/loop.c`` (called as :func:`_advance_call` says): one call from Python
    instead of three, the same FMI calls on the same functions, the same checks.
    Otherwise, or without a C compiler, it is the same work from Python with ``calls``
    and ``time.perf_counter``; an exception of fmpy's traced wrappers becomes the status
    it reports.
    """
    if not (block.flags.c_contiguous and block.dtype == np.float64 and block.ndim == 2):
        raise ValueError("loop_advance: the recording must be a C-contiguous 2-d float64 "
                         "array")
    width = block.shape[1]
    if fmi_version == 2 and not traced:
        from fmus.loop import library_path
        from swdelay.errors import FMUError

        try:
            library = ctypes.CDLL(str(library_path()))
        except (FMUError, OSError):
            library = None
        if library is not None:
            from fmus.loop.abi import AdvanceState

            loop = fmi_loop(fmu, out_vr, n_x, n_out - n_x, u_vr, m)
            now = _raw(library.swd_loop_now, "double (*)(void)")
            state = AdvanceState(loop=ctypes.addressof(loop), block=block.ctypes.data,
                             width=width, u_col=u_col, t0=t0, h=h,
                             deadline=math.inf if limit is None else now() + limit)
            return Advance(_advance_call(library), ctypes.addressof(state),
                           (state, loop, library, block))
    get_real, set_real, _, do_step, comp = calls
    clock, flat = time.perf_counter, block.reshape(-1)
    base, stride, u_offset = block.ctypes.data, block.strides[0], u_col * block.itemsize
    deadline = math.inf if limit is None else clock() + limit

    def call(_handle, k):
        if not finite_row(flat[k * width:(k + 1) * width].tolist()):
            return ADVANCE_NONFINITE
        row = base + k * stride
        which = 1
        try:
            if (status := set_real(comp, u_vr, m, row + u_offset)) > 1:
                return 256 | status
            which = 2
            if (status := do_step(comp, t0 + k * h, h, 1)) > 1:
                return 512 | status
            if clock() > deadline:
                return ADVANCE_TIMEOUT
            which = 3
            if (status := get_real(comp, out_vr, n_out, row + stride)) > 1:
                return 768 | status
        except FMICallException as exc:         # fmpy's traced wrappers raise
            return (which << 8) | exc.status
        return 0

    return Advance(call, 0, block)


def _advance_call(library):
    """``swd_loop_advance`` as the ``advance`` of the extension module
    (:func:`fmus.loop.extension_module`: about 300 instructions a call, against 2,600
    through cffi), or where that cannot be built (no Python headers, a cache that cannot
    be written), through cffi on ``library``: the same C function on the same state."""
    from fmus.loop import extension_module
    from swdelay.errors import FMUError

    try:
        return extension_module().advance
    except (FMUError, OSError):
        return _raw(library.swd_loop_advance, "int (*)(size_t, int64_t)")


def checked(status, name: str) -> None:
    """Raise FMICallException, as fmpy does, for a status above Warning."""
    if status is not None and status > 1:
        raise FMICallException(function=name, status=status)
