"""The contract between a controller and the code that builds and runs it.

:class:`ControllerProtocol` is everything :class:`orchestrator.cosim.CoSimulation` reads
from a controller; any object with these members can close the loop, whether or not it
derives from :class:`controllers.base.Controller`. :class:`ControllerInputs` is what a
scenario hands to a controller class (``Controller.from_inputs``) through
:func:`controllers.registry.build`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class ControllerProtocol(Protocol):
    """What the co-simulation loop needs from a controller.

    At every grid point t_k = t0 + k h the loop calls ``u = controller(t_k, x, sigma)``
    with the measured state x(t_k) and the mode sigma(t_k) on [t_k, t_{k+1}), then records
    :attr:`tau` and :attr:`prediction`. Before the first call it calls :meth:`reset`.

    Attributes
    ----------
    n_states, n_inputs : int
        n and m; they must match the FMU's state outputs and inputs.
    h : float
        The controller's sample time; it must equal the loop's step.
    delay : float
        D_c, the delay the controller assumes (recorded in the result).
    tau : float
        tau(t_k) of (5) at the last call (0 for a law without dwell-time logic).
    prediction : ndarray, shape (n,)
        The prediction of x(t_k + D_c) at the last call.

    Notes
    -----
    An optional ``n_modes`` (p) lets the loop reject a signal using more modes, and an
    optional ``describe() -> dict`` is stored as the result's ``attrs["controller"]``.
    """

    n_states: int
    n_inputs: int
    h: float
    delay: float
    tau: float

    @property
    def prediction(self) -> np.ndarray:
        """The prediction of x(t_k + D_c) at the last call, shape (n,)."""

    def reset(self, t0: float = 0.0, x0=None, u_history=None) -> None:
        """Start a new run at ``t0``; ``u_history`` is the input the plant saw before t0."""

    def __call__(self, t: float, x: np.ndarray, sigma: int) -> np.ndarray:
        """Return u_k, shape (m,), for grid point ``t``, state ``x`` and 1-based mode ``sigma``."""


@dataclass(frozen=True, eq=False)
class ControllerInputs:
    """Everything a scenario knows that a controller class may use to build itself.

    Parameters
    ----------
    A, B : ndarray, shapes (p, n, n) and (p, n, m)
        The plant's modes (1).
    K : ndarray, shape (p, m, n)
        Mode gains with A_i + B_i K_i Hurwitz (u = +K x).
    h : float
        The sample time.
    delay : float
        D_c, the delay the controller assumes.
    discretization : {"exact", "compat"}
        See ``docs/architecture.md``.
    history : {"own", "published"}
        The input-history alignment; ``true_delay`` is the plant's D for "published".
    true_delay : float, optional
        The plant's delay D when ``history="published"``.
    tau_d : float, optional
        The minimum dwell time (2) (set for laws with ``uses_dwell_time``).
    use_dwell_time : bool
        Whether the law may use the dwell time (5)-(6).
    signal : object, optional
        The switching signal (``instants``, ``modes``), set for laws with ``needs_signal``.
    mode : int, optional
        A fixed 1-based mode (``controller.mode``), for laws with ``needs_mode``.
    averages : tuple of ndarray, optional
        (A_bar, B_bar, K_bar) of (8)-(9), set for laws with ``needs_averages`` (computing
        them may solve a convex problem, so they are only computed when asked for).
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    h: float
    delay: float
    discretization: str = "exact"
    history: str = "own"
    true_delay: float | None = None
    tau_d: float | None = None
    use_dwell_time: bool = True
    signal: Any = None
    mode: int | None = None
    averages: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
