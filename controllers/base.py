"""The :class:`Controller` abstract base: grid bookkeeping, tau logic and recording fields.

A controller is called once per communication point t_k = t0 + k h, k = 0, 1, 2, ...,
with the measured state x(t_k) and the mode sigma(t_k) (see the timing contract in
``docs/architecture.md``). It returns u_k, which the plant holds on [t_k, t_{k+1}) and
applies D later; the controller keeps its own record of the u_k it issued.

:class:`controllers.protocol.ControllerProtocol` is what the co-simulation loop needs;
:class:`Controller` implements it and leaves a subclass four public extension points:
:meth:`Controller.step` (the law, required), :meth:`Controller.reset_state`,
:meth:`Controller.predict` and :meth:`Controller.from_inputs` (how the registry builds it
from a scenario). ``docs/controllers.md`` has a complete example.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from math import isfinite
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from controllers._checks import shown
from swdelay.errors import ConfigurationError, DimensionError

if TYPE_CHECKING:
    from controllers.protocol import ControllerInputs

#: Relative tolerance (in units of h) for recognising t as a grid point t0 + k h.
GRID_RTOL = 1e-6
EPS = float(np.finfo(float).eps)
_ULPS = 8 * EPS
_FLOAT64 = np.dtype(np.float64)


class Controller(ABC):
    """Abstract base of the controllers: a subclass defines the law in :meth:`step`.

    A subclass computes its tables in ``__init__`` and ends it with
    ``super().__init__(n_states=..., n_inputs=..., n_modes=..., h=..., ...)``, which
    calls :meth:`reset`. The base checks every call (grid point, shape and finiteness of
    x, range of sigma) and keeps the dwell-time logic of (5)-(6).

    Parameters
    ----------
    n_states, n_inputs, n_modes : int
        n, m and p of the plant (1).
    h : float
        The sample time.
    delay_steps : int
        N with D_c = N h (0 for a law without delay compensation).
    dwell_steps : int, optional
        n_d with tau_d = n_d h; needed for tau.
    use_dwell_time : bool
        Whether :attr:`tau` follows (5)-(6) (needs ``dwell_steps``) or stays 0.
    parameters : mapping, optional
        The law's parameters for :meth:`describe` (arrays are listed).

    Attributes
    ----------
    n_states, n_inputs, n_modes : int
        n, m and p of the plant (1).
    delay : float
        D_c = N h, the delay the controller assumes (0 for :class:`StateFeedback`).
    h : float
        The sample time.
    tau : float
        tau(t_k) of (5) at the last call, in seconds (0 for controllers without it).
    prediction : ndarray, shape (n,)
        The controller's prediction of x(t_k + D_c) at the last call (x0, or zeros,
        before the first call).
    name : str
        Short name used in results ("U1", "U2", "exact", ...).

    Notes
    -----
    Dwell-time logic, eqs (5)-(6): tau_0 is the last switching instant seen in the sigma
    values received (t0 counts as one) and ``tau(t_k) = min(max(0, tau_0 + tau_d - t_k),
    D_c)``; the min is the paper's variant for D_c <= tau_d and is inactive otherwise.
    Because tau_d = n_d h, ``tau(t_k) = n_tau h`` with ``n_tau = min(max(0, k_0 + n_d - k),
    N)``.

    The class attributes below are capability flags that :mod:`controllers.registry`
    reads to build the law from a scenario and to validate the scenario.
    """

    name: ClassVar[str] = "controller"
    #: tau follows (5)-(6) and ``use_dwell_time`` applies (needs ``signal.tau_d``).
    uses_dwell_time: ClassVar[bool] = False
    #: The law looks ahead in the switching signal (``ControllerInputs.signal``).
    needs_signal: ClassVar[bool] = False
    #: The law needs the average matrices (8)-(9) (``ControllerInputs.averages``).
    needs_averages: ClassVar[bool] = False
    #: The law needs one fixed mode number (``controller.mode``).
    needs_mode: ClassVar[bool] = False
    #: The law compensates a delay D_c (it must be a multiple of h).
    needs_delay: ClassVar[bool] = True
    #: Supported ``history`` alignments (:data:`swdelay.constants.HISTORIES`).
    histories: ClassVar[tuple[str, ...]] = ("own",)
    #: Supported ``discretization`` values (:data:`swdelay.constants.DISCRETIZATIONS`).
    discretizations: ClassVar[tuple[str, ...]] = ("exact",)

    def __init__(self, *, n_states: int, n_inputs: int, n_modes: int, h: float,
                 delay_steps: int = 0, dwell_steps: int | None = None,
                 use_dwell_time: bool = False,
                 parameters: Mapping[str, Any] | None = None) -> None:
        N, n_d = delay_steps, dwell_steps
        self.n_states = int(n_states)
        self.n_inputs = int(n_inputs)
        self.n_modes = int(n_modes)
        self.h = float(h)
        self._N = int(N)
        self.delay = self._N * self.h
        self._n_d = n_d
        self._use_dwell = bool(use_dwell_time) and n_d is not None
        self._x_shape = (self.n_states,)
        self._grid_abs = GRID_RTOL * self.h
        self._parameters = dict(parameters or {})
        self.reset()

    @classmethod
    def from_inputs(cls, inputs: ControllerInputs) -> Controller:
        """Build the law from what a scenario provides (used by :mod:`controllers.registry`).

        Override it to make the class usable as ``controller.type`` in a scenario; read
        only the fields of :class:`controllers.protocol.ControllerInputs` your flags ask
        for (``averages`` and ``signal`` are None unless ``needs_averages`` and
        ``needs_signal``).
        """
        raise ConfigurationError(f"controller {cls.name!r}: {cls.__name__} does not define "
                                 "from_inputs(), so it cannot be built from a scenario")

    # -- public API ---------------------------------------------------------------------

    def reset(self, t0: float = 0.0, x0=None, u_history=None) -> None:
        """Forget every past call and start again at ``t0``.

        Parameters
        ----------
        t0 : float
            The first grid point; the next call must be at ``t0``.
        x0 : array_like, shape (n,), optional
            Initial value of :attr:`prediction` (zeros if omitted).
        u_history : float or array_like, shape (m,), optional
            The constant input the plant saw before t0 (U_0 on [-D, 0) in (1)); default 0.
        """
        try:
            t0 = float(t0)
        except (TypeError, ValueError):
            raise ConfigurationError(f"t0: expected a number, got {t0!r}") from None
        if not math.isfinite(t0):
            raise ConfigurationError(f"t0: {t0} is not finite")
        u_hist = self._input_vector(u_history, "u_history")
        prediction = np.zeros(self.n_states) if x0 is None else self._state_vector(x0, "x0")
        self._t0, self._k, self._k0, self._s0, self._sigma_prev = t0, 0, 0, None, None
        self._n_tau, self.tau = 0, 0.0
        self._u_hist, self._prediction, self._x = u_hist, prediction, prediction
        self.reset_state()

    def __call__(self, t: float, x, sigma: int) -> np.ndarray:
        """Return u_k for the grid point ``t = t0 + k h``, state ``x`` and mode ``sigma``.

        Raises
        ------
        ConfigurationError
            If t is off the grid or not the next grid point, sigma is out of range, or x
            has non-finite entries.
        DimensionError
            If x does not have n entries.
        """
        k = self._k
        # fast paths for the common, valid call; anything unusual takes the checked path
        if not (isinstance(t, float)
                and abs(t - (self._t0 + k * self.h)) <= self._grid_abs + _ULPS * abs(t)):
            k = self._grid_index(t)
        if type(x) is np.ndarray and x.dtype is _FLOAT64 and x.shape == self._x_shape:
            x = x.copy()
            # one sum is finite iff every entry is, short of an overflow (then checked)
            if not isfinite(sum(x.tolist())):
                x = self._state_vector(x, f"x at t = {float(t)!r}")
        else:
            x = self._state_vector(x, f"x at t = {float(t)!r}")
        if not (type(sigma) is int and 1 <= sigma <= self.n_modes):
            sigma = self._mode(sigma, t)
        u = self._advance(k, x, sigma)
        return u.copy() if type(u) is np.ndarray else np.array(u, dtype=float)

    def _advance(self, k: int, x: np.ndarray, sigma: int):
        """The part of :meth:`__call__` after its checks: the dwell logic (5)-(6) and
        :meth:`step`; returns u_k as :meth:`step` made it (an array or a list)."""
        if sigma != self._sigma_prev:
            if self._use_dwell or self._s0 is None:
                # without dwell knowledge the (7) part keeps the mode of t0 (it is empty
                # in the exact discretisation; compat U1 keeps its one-term sum)
                self._k0, self._s0 = k, sigma
            self._sigma_prev = sigma
        if self._use_dwell:
            # min(max(0, k_0 + n_d - k), N), without the builtins' cost per call
            n_tau = self._k0 + self._n_d - k
            if n_tau <= 0:
                n_tau = 0
            elif n_tau > self._N:
                n_tau = self._N
            self._n_tau = n_tau
            self.tau = n_tau * self.h
        else:
            self.tau = 0.0
        self._x, self._prediction = x, None
        u = self.step(k, x, sigma)
        self._k = k + 1
        return u

    def loop_call(self, k: int, x: np.ndarray, sigma: int):
        """:meth:`__call__` for a loop that guarantees what it checks: ``k`` is the next
        grid index, ``x`` a float array of shape (n,), ``sigma`` an int in 1..p.

        Used by :class:`orchestrator.cosim.CoSimulation` (whose recording rows satisfy
        this) when the controller's class keeps :meth:`__call__`; only the finiteness of
        x is still checked, and :meth:`step` gets a copy of x as from :meth:`__call__`.
        Returns u_k as :meth:`step` made it, a float array or a list of floats of length
        m; the numbers are those of :meth:`__call__`. Where :attr:`loop_takes_floats`,
        ``x`` may also be a list of n floats, which :meth:`step` then gets as it is.
        """
        if type(x) is list:
            finite = isfinite(sum(x))
        else:
            x = x.copy()
            finite = isfinite(sum(x.tolist()))
        if not finite:
            x = self._state_vector(x, f"x at t = {self._t0 + k * self.h!r}")
        return self._advance(k, x, sigma)

    @property
    def loop_takes_floats(self) -> bool:
        """Whether :meth:`loop_call` may pass x to :meth:`step` as a list of floats (a
        law whose step works on Python floats says so; the loop then skips the array)."""
        return False

    def _keeps_float_step(self, law: type) -> bool:
        """Whether this object's class keeps ``law``'s :meth:`step`, :meth:`predict` and
        :meth:`loop_prediction` and the base's :meth:`loop_call`: then nothing of it reads
        x as an array, ``law``'s float step may take a list and its prediction is the
        law's own list of n floats (:attr:`loop_takes_floats`)."""
        cls = type(self)
        return (cls.step is law.step and cls.predict is law.predict
                and cls.loop_prediction is law.loop_prediction
                and cls.loop_call is Controller.loop_call)

    def loop_prediction(self):
        """:attr:`prediction` for the loop's recording: an array, or a list of floats
        where the law computed it as such (then read at most once per call)."""
        return self.prediction

    @property
    def prediction(self) -> np.ndarray:
        """The prediction of x(t_k + D_c) made at the last call, shape (n,).

        Computed by :meth:`predict` on first access after a call, then kept.
        """
        if self._prediction is None:
            self._prediction = self.predict()
        return self._prediction

    def describe(self) -> dict:
        """Return the controller's parameters as plain Python values (for result metadata).

        Matrices are given as nested lists, so the dict is JSON-serialisable.
        """
        d = {"name": self.name, "class": type(self).__name__, "n_states": self.n_states,
             "n_inputs": self.n_inputs, "n_modes": self.n_modes, "delay": self.delay,
             "h": self.h}
        for key, value in self.parameters().items():
            d[key] = value.tolist() if isinstance(value, np.ndarray) else value
        return d

    def parameters(self) -> dict[str, Any]:
        """The law's parameters (those given to ``__init__``); override to add more."""
        return dict(self._parameters)

    # -- state a subclass reads ---------------------------------------------------------

    @property
    def t0(self) -> float:
        """The first grid point of the current run (set by :meth:`reset`)."""
        return self._t0

    @property
    def delay_steps(self) -> int:
        """N, with D_c = N h."""
        return self._N

    @property
    def tau_steps(self) -> int:
        """n_tau, with tau(t_k) = n_tau h at the current call, (5)-(6)."""
        return self._n_tau

    @property
    def dwell_mode(self) -> int | None:
        """The 1-based mode at the last switch seen, sigma(tau_0) of (7) (None before a call)."""
        return self._s0

    @property
    def u_history(self) -> np.ndarray:
        """The constant input U_0 the plant saw before t0, shape (m,) (set by :meth:`reset`)."""
        return self._u_hist

    # -- extension points ---------------------------------------------------------------

    @abstractmethod
    def step(self, k: int, x: np.ndarray, sigma: int) -> np.ndarray:
        """Return u_k, shape (m,), for grid point k, state x(t_k) and mode sigma(t_k).

        Called by :meth:`__call__` after its checks: k is the next grid index (0, 1, ...
        since :meth:`reset`, t_k = t0 + k h), ``x`` a fresh float array of shape (n,) that
        the method may keep, ``sigma`` an int in 1..p, and :attr:`tau` and
        :attr:`tau_steps` are already those of t_k.
        """

    def reset_state(self) -> None:
        """Clear the law's own state, e.g. its input history (called by :meth:`reset`).

        :attr:`t0` and :attr:`u_history` are already set when it runs. The default
        does nothing (a law without state of its own).
        """
        return None

    def predict(self) -> np.ndarray:
        """The prediction of x(t_k + D_c) at the last call, for :attr:`prediction`.

        Called at most once per call, and only when :attr:`prediction` is read. The
        default is the measured x(t_k), right for a law without delay compensation; a
        predictor overrides it.
        """
        return self._x

    # -- internals ----------------------------------------------------------------------

    def _tau_steps(self, k: int) -> int:
        """n_tau of (5) at step k, from the last switch k_0 seen."""
        if not self._use_dwell:
            return 0
        return min(max(0, self._k0 + self._n_d - k), self._N)

    def _grid_tol(self, t: float) -> float:
        """GRID_RTOL h, widened by a few ulps of t so that late grid points still match."""
        return self._grid_abs + _ULPS * abs(t)

    def _grid_index(self, t) -> int:
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ConfigurationError(f"t: expected a number, got {t!r}") from None
        if not math.isfinite(t):
            raise ConfigurationError(f"t: {t} is not finite")
        k = round((t - self._t0) / self.h)
        if abs(t - (self._t0 + k * self.h)) > self._grid_tol(t):
            raise ConfigurationError(
                f"t = {t!r} is not a grid point t0 + k h (t0 = {self._t0!r}, h = {self.h!r})")
        if k != self._k:
            want = self._t0 + self._k * self.h
            raise ConfigurationError(
                f"t = {t!r} is grid point k = {k} but the next call must be at k = {self._k} "
                f"(t = {want!r}); calls must follow the grid in order without repeats or "
                "gaps (reset() to start over)")
        return k

    def _state_vector(self, x, name: str) -> np.ndarray:
        try:
            arr = np.array(x, dtype=float).reshape(-1) if np.ndim(x) <= 1 else None
        except (TypeError, ValueError):
            raise ConfigurationError(f"{name}: expected {self.n_states} real numbers, "
                                     f"got {x!r}") from None
        if arr is None or arr.shape != (self.n_states,):
            raise DimensionError(f"{name}: shape {np.shape(x)}; expected ({self.n_states},)")
        if not np.all(np.isfinite(arr)):
            i = int(np.argwhere(~np.isfinite(arr))[0, 0])
            raise ConfigurationError(f"{name}: entry [{i + 1}] is {arr[i]}; expected a finite "
                                     "number")
        return arr

    def _input_vector(self, u, name: str) -> np.ndarray:
        if u is None:
            return np.zeros(self.n_inputs)
        try:
            arr = np.array(u, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ConfigurationError(f"{name}: expected real numbers, got {u!r}") from None
        if arr.size == 1:
            arr = np.full(self.n_inputs, arr[0])
        if arr.shape != (self.n_inputs,):
            raise DimensionError(f"{name}: shape {np.shape(u)}; expected ({self.n_inputs},) "
                                 "or a scalar")
        if not np.all(np.isfinite(arr)):
            raise ConfigurationError(f"{name}: {arr} has non-finite entries")
        return arr

    def _mode(self, sigma, t) -> int:
        ok = isinstance(sigma, (int, np.integer)) and not isinstance(sigma, bool)
        if not ok and isinstance(sigma, (float, np.floating)) and float(sigma).is_integer():
            ok = True
        if not ok:
            raise ConfigurationError(f"sigma at t = {shown(t)}: expected an integer mode, "
                                     f"got {shown(sigma)}")
        s = int(sigma)
        if not 1 <= s <= self.n_modes:
            raise ConfigurationError(f"sigma = {s} at t = {shown(t)} is out of range; modes are "
                                     f"1..{self.n_modes}")
        return s
