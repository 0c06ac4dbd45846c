"""What one run records: the preallocated arrays of both loops and the message of a
non-finite row.

:class:`Recording` holds x, u, u_delayed, tau and the prediction of every grid point of a
run of :meth:`orchestrator.cosim.CoSimulation.run` (the Python loop lets the FMU write
into it; the compiled engine, :mod:`orchestrator.engine`, fills separate arrays) and
turns them into a :class:`orchestrator.results.SimulationResult`.
"""

from __future__ import annotations

import numpy as np

from orchestrator.results import SimulationResult


class Recording:
    """Preallocated arrays for one run; ``rows`` counts the grid points recorded.

    The Python loop records x, u_delayed and u of step k in one row of :attr:`block`
    (``[x | u_delayed | u]``, u_delayed left out when the FMU has none), which the FMU
    reads and writes in place; :attr:`x`, :attr:`ud` and :attr:`u` are views of it. With
    ``interleaved=False`` (the compiled engine) they are separate C-contiguous arrays.
    """

    def __init__(self, n_steps: int, n: int, m: int, n_delayed: int | None = None,
                 interleaved: bool = True):
        rows = n_steps + 1
        n_ud = m if n_delayed is None else n_delayed
        if interleaved:
            self.block = np.full((rows, n + n_ud + m), np.nan)
            self.x, self.u = self.block[:, :n], self.block[:, n + n_ud:]
            self.ud = self.block[:, n:n + m] if n_ud else np.full((rows, m), np.nan)
        else:
            self.block = None
            self.x, self.u, self.ud = (np.full((rows, w), np.nan) for w in (n, m, m))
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


def non_finite_message(x, u, k: int, t: float, ud=None) -> str:
    """The message of a non-finite row k: the state, the control, or u_delayed."""
    if not np.all(np.isfinite(x)):
        return f"the FMU returned a non-finite state at t = {t:g} (step {k})"
    if not np.all(np.isfinite(u)):
        return f"the controller returned a non-finite control {u.tolist()} at t = {t:g}"
    if ud is not None and not np.all(np.isfinite(ud)):
        return f"the FMU returned a non-finite u_delayed {ud.tolist()} at t = {t:g} (step {k})"
    return ""
