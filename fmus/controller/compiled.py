"""ctypes binding of the controller core: :class:`CompiledController`.

It has the interface of :class:`controllers.base.Controller` (``__call__(t, x, sigma) ->
u``, ``reset(t0, x0, u_history)``, ``tau``, ``prediction``, ``n_states``, ``n_inputs``,
``n_modes``, ``h``, ``delay``, ``describe()``), so
:meth:`orchestrator.cosim.CoSimulation.run` steps a plant FMU with it as the controller.
This module imports neither ``controllers`` nor ``orchestrator``; a Python controller is
mirrored through its ``describe()`` dictionary (:meth:`CompiledController.like`).
"""

from __future__ import annotations

import ctypes
import functools
import math
from collections.abc import Mapping

import numpy as np

from fmus.controller.build import library_path
from swdelay.errors import ConfigurationError, DimensionError

#: Controller kinds of the core (ctrl_kind in predictor.h), by their names in results.
KINDS = {"state-feedback": 0, "U1": 1, "U2": 2, "exact": 3, "single-mode": 4}
_DISCRETIZATIONS = {"exact": 0, "compat": 1}
_HISTORIES = {"own": 0, "published": 1}
_MSG = 1024
#: Relative tolerance (in units of h) for recognising t as a grid point t0 + k h, as
#: controllers.base.GRID_RTOL.
GRID_RTOL = 1e-6
_EPS = float(np.finfo(float).eps)

_dp = ctypes.POINTER(ctypes.c_double)


class _Params(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("n", ctypes.c_int), ("m", ctypes.c_int),
                ("p", ctypes.c_int), ("A", _dp), ("B", _dp), ("K", _dp), ("A_bar", _dp),
                ("B_bar", _dp), ("K_bar", _dp), ("h", ctypes.c_double),
                ("delay", ctypes.c_double), ("tau_d", ctypes.c_double),
                ("has_tau_d", ctypes.c_int), ("use_dwell_time", ctypes.c_int),
                ("discretization", ctypes.c_int), ("history", ctypes.c_int),
                ("true_delay", ctypes.c_double), ("has_true_delay", ctypes.c_int),
                ("mode", ctypes.c_int), ("signal_instants", _dp),
                ("signal_modes", ctypes.POINTER(ctypes.c_int32)),
                ("signal_length", ctypes.c_int64), ("allocate", ctypes.c_void_p),
                ("release", ctypes.c_void_p), ("direct_max", ctypes.c_int64),
                ("zoh_E", _dp), ("zoh_G", _dp), ("zoh_E_bar", _dp), ("zoh_G_bar", _dp),
                ("conv_block", ctypes.c_int64)]


@functools.cache
def _library(path: str) -> ctypes.CDLL:
    lib = ctypes.CDLL(path)
    vp, sz, msg = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_char_p
    sigs = {
        "ctrl_create": ([ctypes.POINTER(_Params), ctypes.POINTER(vp), msg, sz], ctypes.c_int),
        "ctrl_free": ([vp], None),
        "ctrl_reset": ([vp, ctypes.c_double, vp, vp, msg, sz], ctypes.c_int),
        "ctrl_step": ([vp, ctypes.c_int64, vp, ctypes.c_int, vp, msg, sz], ctypes.c_int),
        "ctrl_input_sum": ([vp, ctypes.POINTER(ctypes.c_int64)], ctypes.c_int),
        "ctrl_step_many": ([vp, ctypes.c_int64, ctypes.c_int64, vp, vp, vp, vp, vp, msg, sz],
                           ctypes.c_int),
        "ctrl_tau": ([vp], ctypes.c_double),
        "ctrl_t0": ([vp], ctypes.c_double),
        "ctrl_prediction": ([vp, vp], None),
        "ctrl_dims": ([vp] + [ctypes.POINTER(ctypes.c_int)] * 3
                      + [ctypes.POINTER(ctypes.c_int64)] * 2, None),
        "ctrl_nbytes": ([vp], sz),
        "ctrl_state_size": ([vp], sz),
        "ctrl_serialize": ([vp, vp, sz, msg, sz], ctypes.c_int),
        "ctrl_deserialize": ([vp, vp, sz, msg, sz], ctypes.c_int),
        "ctrl_zoh": ([vp, vp, ctypes.c_int, ctypes.c_int, ctypes.c_double, vp, vp, msg, sz],
                     ctypes.c_int),
    }
    for name, (args, res) in sigs.items():
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, res
    return lib


def _raise(status: int, buf) -> None:
    text = buf.value.decode("utf-8", "replace")
    if status == 2:
        raise DimensionError(text)
    if status == 3:
        raise MemoryError(text)
    raise ConfigurationError(text)


def _array(value, name: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name}: expected an array of real numbers, got "
                                 f"{value!r}") from None
    if arr.shape != shape:
        raise DimensionError(f"{name}: shape {arr.shape}; expected {shape}")
    return np.ascontiguousarray(arr)


def zoh(A, B, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``e^{A h}`` and ``int_0^h e^{A r} dr B`` computed by the core with the plant's expm.

    The same pair as :func:`swdelay.linalg.zoh` (scipy's expm), to within a few ulps; the
    core builds every coefficient table from it.
    """
    A = np.ascontiguousarray(A, dtype=np.float64)
    B = np.ascontiguousarray(B, dtype=np.float64)
    if A.ndim != 2 or B.ndim != 2 or A.shape[0] != A.shape[1] or B.shape[0] != A.shape[0]:
        raise DimensionError(f"A, B: shapes {A.shape} and {B.shape}; expected (n, n), (n, m)")
    n, m = B.shape
    E, G = np.zeros((n, n)), np.zeros((n, m))
    lib, buf = _library(str(library_path())), ctypes.create_string_buffer(_MSG)
    status = lib.ctrl_zoh(A.ctypes.data, B.ctypes.data, n, m, float(h), E.ctypes.data,
                          G.ctypes.data, buf, _MSG)
    if status != 0:
        _raise(status, buf)
    return E, G


class CompiledController:
    """A predictor controller stepped by the C core (``fmus/controller/predictor.c``).

    Parameters
    ----------
    kind : {"U1", "U2", "exact", "state-feedback", "single-mode"}
        The law: U1 (3)-(7), U2 (10)-(12), the exact predictor (18), u = K_sigma x, or the
        exact predictor of one fixed mode.
    A, B : array_like, shapes (p, n, n) and (p, n, m)
        The plant's modes (1).
    K : array_like, shape (p, m, n), optional
        Mode gains (u = +K x); every kind but U1.
    A_bar, B_bar, K_bar : array_like, optional
        Average matrices (8) and gain (9) of U1.
    delay : float
        D_c, a positive multiple of h (not for state feedback).
    h : float
        The sample time.
    tau_d : float, optional
        The minimum dwell time (2), a multiple of h; required by U1/U2 with
        ``use_dwell_time``.
    use_dwell_time : bool
        False: tau = 0 for ever (the no-dwell designs).
    discretization : {"exact", "compat"}
    history : {"own", "published"}
    true_delay : float, optional
        The plant's D, for ``history="published"``.
    mode : int, optional
        The single-mode predictor's mode (1-based).
    signal : object, optional
        For the exact predictor: ndarray attributes ``instants`` and ``modes`` (1-based),
        e.g. ``orchestrator.signals.SwitchingSignal``.
    direct_max : int
        Windows of at most this many coefficients (terms x n x m) are summed directly,
        longer ones in running (Horner) form; 0 is the core's default
        (``CTRL_DIRECT_SIZE`` = 128 of ``core.h``), -1 the running form for every window.
        U1's and U2's input sum is the folded c(l), running tails or the FFT form (see
        ``conv_block``): the core's cost model chooses at 0 and -1, a value of at least
        (D/h + 1) n m makes it folded unless ``conv_block`` > 0 (:attr:`input_sum` tells
        which).
    conv_block : int
        U1's and U2's input sum as the folded c(l) by a blocked FFT convolution
        (``fmus/controller/conv.c``), independent of p, O(m^2 (B + D/h / B) + m log B)
        per step: 0 where the core's cost model finds it the cheapest form (with one or
        two levels of blocks), -1 never, a power of 2 (>= 2) always, with one level of
        blocks of that many steps.
    zoh : mapping, optional
        Zero-order holds to use instead of the core's expm: ``"E"`` (p, n, n) and ``"G"``
        (p, n, m) of the modes, for U1 ``"E_bar"`` (n, n) and ``"G_bar"`` (n, m) of the
        averages (e.g. ``swdelay.linalg.zoh`` of a Python controller being mirrored, so
        that both use the same coefficients).

    Raises
    ------
    DimensionError
        If a shape is inconsistent or out of the core's limits.
    ConfigurationError
        For any invalid value (the core's message names the parameter).

    Notes
    -----
    The numerics are those of ``controllers.predictors`` (``fmus/controller/readme.md``);
    the core checks sizes, finiteness, the multiples of h and the signal table, not the
    design conditions (stabilizability, Hurwitz gains), which the Python controllers check.
    """

    def __init__(self, kind: str, A, B, K=None, *, A_bar=None, B_bar=None, K_bar=None,
                 delay=None, h, tau_d=None, use_dwell_time: bool = True,
                 discretization: str = "exact", history: str = "own", true_delay=None,
                 mode=None, signal=None, direct_max: int = 0, conv_block: int = 0,
                 zoh=None):
        self._handle = None
        if kind not in KINDS:
            raise ConfigurationError(f"kind: {kind!r} is not one of {', '.join(KINDS)}")
        A = np.array(A, dtype=np.float64) if not isinstance(A, np.ndarray) else A
        B = np.array(B, dtype=np.float64) if not isinstance(B, np.ndarray) else B
        if A.ndim != 3 or B.ndim != 3 or A.shape[1] != A.shape[2] or B.shape[:2] != A.shape[:2]:
            raise DimensionError(f"A, B: shapes {A.shape} and {B.shape}; expected (p, n, n) "
                                 "and (p, n, m)")
        p, n, m = B.shape
        keep = {"A": _array(A, "A", (p, n, n)), "B": _array(B, "B", (p, n, m))}
        par = _Params(kind=KINDS[kind], n=n, m=m, p=p)
        if kind == "U1":
            for name, value, shape in (("A_bar", A_bar, (n, n)), ("B_bar", B_bar, (n, m)),
                                       ("K_bar", K_bar, (m, n))):
                if value is None:
                    raise ConfigurationError(f"{name}: required by U1")
                keep[name] = _array(value, name, shape)
        else:
            if K is None:
                raise ConfigurationError(f"K: required by {kind}")
            keep["K"] = _array(K, "K", (p, m, n))
        for name, arr in keep.items():
            setattr(par, name, arr.ctypes.data_as(_dp))
        par.h = self._number(h, "h")
        par.delay = 0.0 if delay is None else self._number(delay, "delay")
        if kind not in ("state-feedback",) and delay is None:
            raise ConfigurationError(f"delay: required by {kind}")
        par.has_tau_d = tau_d is not None
        par.tau_d = self._number(tau_d, "tau_d") if tau_d is not None else 0.0
        par.use_dwell_time = bool(use_dwell_time) and kind in ("U1", "U2")
        if discretization not in _DISCRETIZATIONS:
            raise ConfigurationError(f"discretization: {discretization!r} is not one of "
                                     "'exact', 'compat'")
        if history not in _HISTORIES:
            raise ConfigurationError(f"history: {history!r} is not one of 'own', 'published'")
        par.discretization = _DISCRETIZATIONS[discretization]
        par.history = _HISTORIES[history]
        par.has_true_delay = true_delay is not None
        par.true_delay = self._number(true_delay, "true_delay") if true_delay is not None else 0.0
        if kind == "single-mode":
            if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)):
                raise ConfigurationError(f"mode: {mode!r} is not a mode number in 1..{p}")
            par.mode = int(mode)
        if kind == "exact":
            instants, modes = self._signal(signal)
            keep["instants"], keep["modes"] = instants, modes
            par.signal_instants = instants.ctypes.data_as(_dp)
            par.signal_modes = modes.ctypes.data_as(ctypes.POINTER(ctypes.c_int32))
            par.signal_length = instants.size
        par.direct_max = self._int64(direct_max, "direct_max")
        par.conv_block = self._int64(conv_block, "conv_block")
        shapes = {"E": (p, n, n), "G": (p, n, m), "E_bar": (n, n), "G_bar": (n, m)}
        for key, value in (zoh or {}).items():
            if key not in shapes:
                raise ConfigurationError(f"zoh: unknown key {key!r} (expected "
                                         f"{', '.join(shapes)})")
            arr = _array(value, f"zoh[{key!r}]", shapes[key])
            keep[f"zoh_{key}"] = arr
            setattr(par, f"zoh_{key}", arr.ctypes.data_as(_dp))
        self._lib = _library(str(library_path()))
        self._msg = ctypes.create_string_buffer(_MSG)
        handle = ctypes.c_void_p()
        status = self._lib.ctrl_create(ctypes.byref(par), ctypes.byref(handle), self._msg, _MSG)
        if status != 0:
            _raise(status, self._msg)
        self._handle = handle
        self.name = kind
        self.n_states, self.n_inputs, self.n_modes = n, m, p
        self.h = float(h)
        N = ctypes.c_int64()
        self._lib.ctrl_dims(handle, None, None, None, ctypes.byref(N), None)
        self._N = int(N.value)
        self.delay = self._N * self.h
        self._given = {"delay": delay, "direct_max": int(direct_max),
                       "conv_block": int(conv_block)}
        self._params = {"kind": kind, **{k: v for k, v in keep.items()},
                        "tau_d": None if tau_d is None else float(tau_d),
                        "use_dwell_time": bool(use_dwell_time),
                        "discretization": discretization, "history": history,
                        "true_delay": None if true_delay is None else float(true_delay),
                        "mode": None if mode is None else int(mode)}
        self._x = np.zeros(n)
        self._u = np.zeros(m)
        self._P = np.zeros(n)
        self._xp, self._up, self._Pp = self._x.ctypes.data, self._u.ctypes.data, self._P.ctypes.data
        self._step = self._lib.ctrl_step
        self._x_shape = (n,)
        self.reset()

    # -- construction helpers -------------------------------------------------------------

    @staticmethod
    def _number(value, name: str) -> float:
        if isinstance(value, bool):
            raise ConfigurationError(f"{name}: expected a number, got {value!r}")
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ConfigurationError(f"{name}: expected a number, got {value!r}") from None

    @staticmethod
    def _int64(value, name: str) -> int:
        """An integer option of the core, refused in one line unless it fits int64."""
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigurationError(f"{name}: expected an integer, got {value!r}")
        if not -2**63 <= int(value) < 2**63:
            raise ConfigurationError(f"{name} = {int(value)} is out of range (a 64-bit integer)")
        return int(value)

    @staticmethod
    def _signal(signal):
        try:
            instants = np.ascontiguousarray(np.asarray(signal.instants, dtype=np.float64)
                                            .reshape(-1))
            raw = np.asarray(signal.modes).reshape(-1)
        except (AttributeError, TypeError, ValueError):
            raise ConfigurationError(f"signal: expected an object with arrays 'instants' and "
                                     f"'modes', got {signal!r}") from None
        if instants.size != raw.size:
            raise DimensionError(f"signal: {instants.size} instants and {raw.size} modes; "
                                 "expected the same number")
        as_float = raw.astype(np.float64) if raw.size else raw
        if raw.size and (not np.all(np.isfinite(as_float)) or np.any(as_float % 1 != 0)
                         or np.any(np.abs(as_float) > 2**31 - 1)):
            raise ConfigurationError("signal.modes: expected integers")
        return instants, np.ascontiguousarray(raw.astype(np.int32))

    @classmethod
    def like(cls, description: Mapping, signal=None, **options) -> CompiledController:
        """The compiled twin of a Python controller, from its ``describe()`` dictionary.

        Parameters
        ----------
        description : mapping
            ``controller.describe()`` of a :mod:`controllers.predictors` controller.
        signal : object, optional
            The exact predictor's signal (default: ``description["signal"]``).
        **options
            Passed on (``direct_max``, ``conv_block``).
        """
        d = dict(description)
        kind = d.get("name")
        if signal is None and "signal" in d:
            sig = d["signal"]
            signal = type("Signal", (), {"instants": np.asarray(sig["instants"], dtype=float),
                                         "modes": np.asarray(sig["modes"])})()
        keys = ("K", "A_bar", "B_bar", "K_bar", "tau_d", "use_dwell_time", "discretization",
                "history", "true_delay", "mode")
        kwargs = {k: d[k] for k in keys if k in d and d[k] is not None}
        if kind != "state-feedback":
            kwargs["delay"] = d["delay"]
        return cls(kind, d["A"], d["B"], h=d["h"], signal=signal, **kwargs, **options)

    def with_signal(self, signal) -> CompiledController:
        """The same exact predictor looking ahead in another switching signal.

        Every other parameter (and the zero-order holds given to this one) is reused, so
        the twin of an exact predictor built for ``signal`` is obtained without building
        the Python controller (a batch worker's cached design, one per Monte Carlo
        sample). The tables are rebuilt by the core (a fraction of a millisecond).

        Raises
        ------
        ConfigurationError
            For another kind of controller, or a signal the core refuses.
        """
        if self.name != "exact":
            raise ConfigurationError(f"with_signal: the {self.name} controller does not look "
                                     "ahead in a signal; only the exact predictor does")
        p = self._params
        zoh = {key[4:]: p[key] for key in ("zoh_E", "zoh_G") if key in p}
        return type(self)("exact", p["A"], p["B"], p["K"], delay=self._given["delay"],
                          h=self.h, discretization=p["discretization"], history=p["history"],
                          true_delay=p["true_delay"], signal=signal,
                          direct_max=self._given["direct_max"],
                          conv_block=self._given["conv_block"], zoh=zoh or None)

    def __del__(self):
        handle, self._handle = getattr(self, "_handle", None), None
        if handle is not None:
            self._lib.ctrl_free(handle)

    # -- the controller protocol ----------------------------------------------------------

    def reset(self, t0: float = 0.0, x0=None, u_history=None) -> None:
        """Forget every past call and start again at ``t0`` (as ``Controller.reset``).

        Parameters
        ----------
        t0 : float
            The first grid point.
        x0 : array_like, shape (n,), optional
            Initial value of :attr:`prediction` (zeros if omitted).
        u_history : float or array_like, shape (m,), optional
            The constant input before t0; default 0.
        """
        t0 = self._number(t0, "t0")
        x0a = None if x0 is None else _array(np.reshape(x0, -1) if np.ndim(x0) <= 1 else x0,
                                              "x0", (self.n_states,))
        uh = None
        if u_history is not None:
            uh = np.array(u_history, dtype=float).reshape(-1)
            if uh.size == 1:
                uh = np.full(self.n_inputs, uh[0])
            uh = _array(uh, "u_history", (self.n_inputs,))
        status = self._lib.ctrl_reset(self._handle, t0,
                                      None if x0a is None else x0a.ctypes.data,
                                      None if uh is None else uh.ctypes.data, self._msg, _MSG)
        if status != 0:
            _raise(status, self._msg)
        self._t0, self._k = t0, 0

    def __call__(self, t: float, x, sigma: int) -> np.ndarray:
        """Return u_k for the grid point ``t = t0 + k h``, state ``x`` and mode ``sigma``."""
        k = self._k
        if not (isinstance(t, float) and abs(t - (self._t0 + k * self.h)) <= self._tol(t)):
            k = self._grid_index(t)
        if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == self._x_shape:
            self._x[:] = x
        else:
            self._x[:] = _array(np.reshape(x, -1) if np.ndim(x) <= 1 else x,
                                f"x at t = {t!r}", self._x_shape)
        if type(sigma) is not int:
            sigma = self._mode(sigma, t)
        status = self._step(self._handle, k, self._xp, sigma, self._up, self._msg, _MSG)
        if status != 0:
            _raise(status, self._msg)
        self._k = k + 1
        return self._u.copy()

    def step_many(self, xs, sigmas, *, record: bool = True):
        """Step the next ``len(xs)`` grid points in one call into the core (open loop).

        Parameters
        ----------
        xs : array_like, shape (count, n)
            The states x_k of consecutive grid points, starting at the next one.
        sigmas : array_like of int, shape (count,)
            The modes sigma_k.
        record : bool
            Also return the prediction and tau after every step.

        Returns
        -------
        u : ndarray, shape (count, m)
        P, tau : ndarray, shapes (count, n) and (count,)
            Only with ``record``.
        """
        xs = _array(xs, "xs", (len(xs), self.n_states))
        sig = np.asarray(sigmas)
        if sig.shape != (xs.shape[0],) or (sig.size and not np.all(sig == np.round(sig))):
            raise DimensionError(f"sigmas: shape {sig.shape}; expected ({xs.shape[0]},) "
                                 "integers")
        sig = np.ascontiguousarray(sig, dtype=np.int32)
        count = xs.shape[0]
        us = np.zeros((count, self.n_inputs))
        Ps = np.zeros((count, self.n_states)) if record else None
        taus = np.zeros(count) if record else None
        status = self._lib.ctrl_step_many(
            self._handle, self._k, count, xs.ctypes.data, sig.ctypes.data, us.ctypes.data,
            None if Ps is None else Ps.ctypes.data, None if taus is None else taus.ctypes.data,
            self._msg, _MSG)
        k = ctypes.c_int64()
        self._lib.ctrl_dims(self._handle, None, None, None, None, ctypes.byref(k))
        self._k = int(k.value)
        if status != 0:
            _raise(status, self._msg)
        return (us, Ps, taus) if record else us

    @property
    def tau(self) -> float:
        """tau(t_k) of (5)-(6) at the last call, seconds."""
        return self._lib.ctrl_tau(self._handle)

    @property
    def prediction(self) -> np.ndarray:
        """The prediction of x(t_k + D_c) of the last call (x0 before the first one)."""
        self._lib.ctrl_prediction(self._handle, self._Pp)
        return self._P.copy()

    @property
    def nbytes(self) -> int:
        """Bytes held by the core's tables, history and scratch."""
        return int(self._lib.ctrl_nbytes(self._handle))

    @property
    def input_sum(self) -> tuple[str, tuple[int, ...]]:
        """The form the core chose for U1's / U2's input sum in u, and its blocks.

        ``("folded", ())``: the folded c(l) summed directly; ``("running", ())``: running
        tails; ``("fft", (B,))`` or ``("fft", (B1, B2))``: the FFT convolution with one or
        two levels of blocks of that many steps; ``("none", ())`` for the exact predictor
        and state feedback.
        """
        blocks = (ctypes.c_int64 * 2)()
        form = self._lib.ctrl_input_sum(self._handle, blocks)
        return ({0: "folded", 1: "running", 2: "fft"}.get(form, "none"),
                tuple(int(b) for b in blocks if b > 0))

    def describe(self) -> dict:
        """Parameters as plain Python values (matrices as nested lists), for result metadata."""
        d = {"name": self.name, "class": type(self).__name__, "engine": "c",
             "n_states": self.n_states, "n_inputs": self.n_inputs, "n_modes": self.n_modes,
             "delay": self.delay, "h": self.h}
        for key, value in self._params.items():
            if key in ("instants", "modes"):
                continue
            d[key] = value.tolist() if isinstance(value, np.ndarray) else value
        if "instants" in self._params:
            d["signal"] = {"instants": self._params["instants"].tolist(),
                           "modes": self._params["modes"].tolist()}
        return d

    # -- state ----------------------------------------------------------------------------

    def get_state(self) -> bytes:
        """The whole dynamic state (counters, dwell logic, input history) as bytes."""
        size = self._lib.ctrl_state_size(self._handle)
        out = ctypes.create_string_buffer(size)
        status = self._lib.ctrl_serialize(self._handle, out, size, self._msg, _MSG)
        if status != 0:
            _raise(status, self._msg)
        return out.raw

    def set_state(self, blob: bytes) -> None:
        """Restore a state from :meth:`get_state` of a controller with the same parameters.

        Raises
        ------
        ConfigurationError
            If the blob is damaged (checksum, sizes, values) or belongs to a controller
            with other parameters; the controller is then unchanged.
        """
        if not isinstance(blob, (bytes, bytearray)):
            raise ConfigurationError(f"state: expected bytes, got {type(blob).__name__}")
        data = bytes(blob)
        status = self._lib.ctrl_deserialize(self._handle, data, len(data), self._msg, _MSG)
        if status != 0:
            _raise(status, self._msg)
        k = ctypes.c_int64()
        self._lib.ctrl_dims(self._handle, None, None, None, None, ctypes.byref(k))
        self._k = int(k.value)
        self._t0 = float(self._lib.ctrl_t0(self._handle))

    # -- internals ------------------------------------------------------------------------

    def _tol(self, t: float) -> float:
        return GRID_RTOL * self.h + 8 * _EPS * abs(t)

    def _grid_index(self, t) -> int:
        t = self._number(t, "t")
        if not math.isfinite(t):
            raise ConfigurationError(f"t: {t} is not finite")
        k = round((t - self._t0) / self.h)
        if abs(t - (self._t0 + k * self.h)) > self._tol(t):
            raise ConfigurationError(f"t = {t!r} is not a grid point t0 + k h (t0 = "
                                     f"{self._t0!r}, h = {self.h!r})")
        return int(k)

    def _mode(self, sigma, t) -> int:
        ok = isinstance(sigma, (int, np.integer)) and not isinstance(sigma, bool)
        if not ok and isinstance(sigma, (float, np.floating)) and float(sigma).is_integer():
            ok = True
        if not ok:
            raise ConfigurationError(f"sigma at t = {t!r}: expected an integer mode, got "
                                     f"{sigma!r}")
        s = int(sigma)
        if not -2**31 <= s < 2**31:
            raise ConfigurationError(f"sigma = {s} at t = {t!r} is out of range; modes are "
                                     f"1..{self.n_modes}")
        return s
