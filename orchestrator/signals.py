"""Switching signals sigma(t): right-continuous, piecewise-constant mode schedules.

A :class:`SwitchingSignal` holds the switching instants t_0 = 0 < t_1 < ... and the
(1-based) mode active on each interval [t_k, t_{k+1}); the last mode stays active for
ever. The dwell-time assumption (2) of the paper asks tau_d <= t_{k+1} - t_k <= bar tau_d.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from swdelay.errors import ConfigurationError

#: Relative tolerance used when comparing instants with grid points and durations.
TIME_RTOL = 1e-9


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class SwitchingSignal:
    """A right-continuous, piecewise-constant switching signal sigma(t).

    Parameters
    ----------
    instants : array_like of float
        Switching instants, strictly increasing, the first one 0.0.
    modes : array_like of int
        ``modes[k]`` (1-based) is active on ``[instants[k], instants[k+1])``; the last one
        stays active after the last instant.

    Raises
    ------
    ConfigurationError
        If the instants do not start at 0, are not strictly increasing or finite, or the
        modes are not integers >= 1 (every problem is listed).

    Examples
    --------
    >>> s = SwitchingSignal([0.0, 1.0], [1, 2])
    >>> s.mode_at(0.5), s.mode_at(1.0)
    (1, 2)
    """

    instants: np.ndarray
    modes: np.ndarray

    def __post_init__(self) -> None:
        instants = np.array(self.instants, dtype=float).reshape(-1)
        raw_modes = np.array(self.modes).reshape(-1)
        problems = _structure_problems(instants, raw_modes)
        if problems:
            raise ConfigurationError(problems)
        object.__setattr__(self, "instants", _readonly(instants))
        object.__setattr__(self, "modes", _readonly(raw_modes.astype(np.int64)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SwitchingSignal):
            return NotImplemented
        return (np.array_equal(self.instants, other.instants)
                and np.array_equal(self.modes, other.modes))

    def __hash__(self) -> int:
        return hash((self.instants.tobytes(), self.modes.tobytes()))

    def __repr__(self) -> str:
        pairs = ", ".join(f"{t:g}->{m}" for t, m in zip(self.instants[:6], self.modes[:6]))
        more = ", ..." if len(self.modes) > 6 else ""
        return f"SwitchingSignal({pairs}{more})"

    def __len__(self) -> int:
        return len(self.modes)

    # -- evaluation -----------------------------------------------------------------

    def _index(self, t):
        t = np.asarray(t, dtype=float)
        tol = TIME_RTOL * np.maximum(1.0, np.abs(t))
        return np.searchsorted(self.instants, t + tol, side="right") - 1

    def mode_at(self, t):
        """Return sigma(t), right-continuous: the mode switched to at t_k is active at t_k.

        Parameters
        ----------
        t : float or array_like
            Time(s) >= 0. An instant within a relative 1e-9 of a switching instant counts as
            that instant, so grid points ``k * h`` hit the switch they are meant to hit.

        Returns
        -------
        int or ndarray of int
            The 1-based mode(s), with the shape of ``t``.
        """
        idx = self._index(t)
        if np.any(idx < 0):
            raise ConfigurationError(f"sigma(t) is undefined before t = 0 (got t = {t!r})")
        out = self.modes[idx]
        return int(out) if np.ndim(out) == 0 else out

    def last_switch(self, t):
        """Return the last switching instant <= t (t = 0 counts as one), vectorised."""
        idx = self._index(t)
        if np.any(idx < 0):
            raise ConfigurationError(f"no switching instant before t = {t!r}")
        out = self.instants[idx]
        return float(out) if np.ndim(out) == 0 else out

    def modes_on_grid(self, h: float, n_steps: int, t0: float = 0.0) -> np.ndarray:
        """Return sigma(t_k) for t_k = t0 + k h, k = 0 .. n_steps (exact integer arithmetic).

        The instants must lie on that grid (:meth:`on_grid`); each is mapped to its step
        index first, so no floating-point comparison decides a mode. ConfigurationError
        for a t0 before the signal's start (where sigma is undefined).
        """
        if not t0 >= 0.0:
            raise ConfigurationError(f"t0 = {t0!r} lies before the switching signal's start "
                                     f"0.0 (or is not a number): sigma(t0) is undefined")
        steps = self.grid_steps(h, t0)
        k = np.arange(n_steps + 1)
        return self.modes[np.searchsorted(steps, k, side="right") - 1]

    # -- grid -------------------------------------------------------------------------

    def _from_t0(self, h: float, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """The instants relative to t0, and which lie before it (beyond rtol 1e-9)."""
        rel = self.instants - t0
        return rel, rel < -TIME_RTOL * np.maximum(np.abs(rel), h)

    def off_grid(self, h: float, t0: float = 0.0) -> list[float]:
        """Return the instants from t0 on that are not on the grid t0 + k h (integer k,
        rtol 1e-9); an instant before t0 only decides the mode at t0, wherever it lies."""
        rel, before = self._from_t0(h, t0)
        tol = TIME_RTOL * np.maximum(np.abs(rel), h)
        bad = (np.abs(np.rint(rel / h) * h - rel) > tol) & ~before
        return [float(t) for t in self.instants[bad]]

    def on_grid(self, h: float, t0: float = 0.0) -> bool:
        """True when every switching instant from t0 on lies on the grid t0 + k h."""
        return not self.off_grid(h, t0)

    def grid_steps(self, h: float, t0: float = 0.0) -> np.ndarray:
        """Return the step index k of each instant t0 + k h; an instant before t0 gets the
        step before it (negative, rounded down: the order is kept); ConfigurationError if
        one from t0 on is off the grid."""
        bad = self.off_grid(h, t0)
        if bad:
            listed = ", ".join(f"{t!r}" for t in bad[:5])
            if t0 == 0.0:
                grid, fix = (f"h = {h!r}",
                             "use SwitchingSignal.snap(h) or signal.snap = true")
            else:           # snap rounds to multiples of h, which t0 + k h are not
                grid, fix = (f"t0 + k h (t0 = {t0!r}, h = {h!r})",
                             "the switching instants from t0 on must be t0 + k h")
            raise ConfigurationError(f"switching instant(s) {listed} not on the grid {grid} "
                                     f"({len(bad)} off the grid); {fix}")
        rel, before = self._from_t0(h, t0)
        steps = np.where(before, np.minimum(np.floor(rel / h), -1.0), np.rint(rel / h))
        return steps.astype(np.int64)

    def snap(self, h: float) -> SwitchingSignal:
        """Return the signal with every instant rounded to the nearest multiple of ``h``.

        Warns (``UserWarning``) when an instant moves; raises ConfigurationError when two
        instants fall on the same grid point.
        """
        bad = self.off_grid(h)
        if not bad:
            return self
        steps = np.rint(self.instants / h).astype(np.int64)
        if np.any(np.diff(steps) <= 0):
            raise ConfigurationError(f"snapping to h = {h!r} merges switching instants")
        warnings.warn(f"snapped {len(bad)} switching instant(s) to the grid h = {h!r} "
                      f"(first: {bad[0]!r} -> {round(bad[0] / h) * h!r})",
                      UserWarning, stacklevel=2)
        return SwitchingSignal(steps * h, self.modes)

    # -- validation -------------------------------------------------------------------

    def problems(self, tau_d=None, tau_bar_d=None, n_modes=None, horizon=None) -> list[str]:
        """Return every violation of the dwell bounds (2) and the mode range, as messages.

        Interval k (1-based) is [t_{k-1}, t_k). With ``horizon`` only the intervals that
        start before it are checked, and the last one, cut at the horizon, is checked
        against ``tau_bar_d`` only (it may legitimately be shorter than tau_d).
        """
        out: list[str] = []
        if n_modes is not None:
            for k, m in enumerate(self.modes):
                if m > n_modes:
                    out.append(f"interval {k + 1} starting at {self.instants[k]:g}: mode {m} "
                               f"out of range 1..{n_modes}")
        ends = np.append(self.instants[1:], np.inf if horizon is None else float(horizon))
        for k, (a, b) in enumerate(zip(self.instants, ends)):
            if horizon is not None and a >= horizon:
                break
            complete = k + 1 < len(self.instants)
            out.extend(_interval_problems(k, a, b, complete, tau_d, tau_bar_d))
        return out

    def validate(self, tau_d=None, tau_bar_d=None, n_modes=None, horizon=None) -> None:
        """Raise ConfigurationError listing every problem from :meth:`problems`.

        Examples
        --------
        >>> SwitchingSignal([0, 1.826, 2.1], [1, 3, 2]).validate(tau_d=0.9)
        Traceback (most recent call last):
        ...
        swdelay.errors.ConfigurationError: interval 2 [1.826, 2.1) lasts 0.274 < tau_d = 0.9
        """
        problems = self.problems(tau_d, tau_bar_d, n_modes, horizon)
        if problems:
            raise ConfigurationError(problems)

    # -- construction -----------------------------------------------------------------

    @classmethod
    def random(cls, n_modes: int, tau_d: float, tau_bar_d: float, horizon: float,
               rng=None, grid: float | None = None, first_mode: int | None = None
               ) -> SwitchingSignal:
        """Draw a signal satisfying the dwell bounds (2) up to ``horizon``.

        Each dwell is uniform on [tau_d, tau_bar_d]; with ``grid = h`` it is a whole number
        of steps drawn uniformly from ceil(tau_d / h) .. floor(tau_bar_d / h), so every
        instant is a multiple of h. Each new mode is uniform over the n_modes - 1 modes other
        than the current one (never a repeat). The first mode is uniform unless given.

        Parameters
        ----------
        n_modes : int
            Number of modes p >= 2 (with p = 1 the signal is constant).
        tau_d, tau_bar_d : float
            Dwell bounds, 0 < tau_d <= tau_bar_d.
        horizon : float
            Instants are drawn until one reaches ``horizon``; the last instant is < horizon.
        rng : numpy.random.Generator or int or None
            Generator or seed (``numpy.random.default_rng(rng)``).
        grid : float, optional
            Communication step h.
        first_mode : int, optional
            sigma(0); drawn uniformly when omitted.
        """
        rng = np.random.default_rng(rng)
        _check_random_args(n_modes, tau_d, tau_bar_d, horizon, grid)
        mode = int(rng.integers(1, n_modes + 1)) if first_mode is None else int(first_mode)
        instants, modes, t = [0.0], [mode], 0
        lo, hi = _dwell_range(tau_d, tau_bar_d, grid)
        while n_modes > 1:
            t += int(rng.integers(lo, hi + 1)) if grid else float(rng.uniform(lo, hi))
            time = t * grid if grid else t
            if time >= horizon:
                break
            mode = int(rng.choice([m for m in range(1, n_modes + 1) if m != mode]))
            instants.append(time)
            modes.append(mode)
        return cls(instants, modes)

    @classmethod
    def from_csv(cls, path) -> SwitchingSignal:
        """Read a CSV file with the columns ``time,mode`` (header required)."""
        text = Path(path).read_text()
        return cls._from_csv_text(text, str(path))

    @classmethod
    def _from_csv_text(cls, text: str, where: str) -> SwitchingSignal:
        reader = csv.DictReader(io.StringIO(text))
        if reader.fieldnames is None or [f.strip() for f in reader.fieldnames] != ["time", "mode"]:
            raise ConfigurationError(f"{where}: expected the header 'time,mode', "
                                     f"got {reader.fieldnames!r}")
        times, modes = [], []
        for line, row in enumerate(reader, start=2):
            try:
                times.append(float(row["time"]))
                modes.append(int(row["mode"]))
            except (TypeError, ValueError):
                raise ConfigurationError(f"{where}:{line}: cannot read {row!r}") from None
        return cls(times, modes)

    def to_csv(self, path=None) -> str | None:
        """Write ``time,mode`` rows (repr precision); return the text when ``path`` is None."""
        lines = ["time,mode"] + [f"{t!r},{m}" for t, m in zip(self.instants.tolist(),
                                                               self.modes.tolist())]
        text = "\n".join(lines) + "\n"
        if path is None:
            return text
        Path(path).write_text(text)
        return None

    @classmethod
    def paper(cls) -> SwitchingSignal:
        """The switching signal of the paper's Figures 4-9 and Table 1 (shipped CSV)."""
        ref = resources.files("orchestrator").joinpath("data/paper_switching_signal.csv")
        return cls._from_csv_text(ref.read_text(), "paper_switching_signal.csv")


def _structure_problems(instants: np.ndarray, modes: np.ndarray) -> list[str]:
    out = []
    if len(instants) == 0:
        return ["switching signal: at least one instant (0.0) is required"]
    if len(instants) != len(modes):
        out.append(f"switching signal: {len(instants)} instants but {len(modes)} modes")
    if not np.all(np.isfinite(instants)):
        out.append("switching signal: instants must be finite")
    elif instants[0] != 0.0:
        out.append(f"switching signal: the first instant must be 0.0, got {instants[0]!r}")
    steps = np.diff(instants)
    for k in np.flatnonzero(~(steps > 0)):
        out.append(f"switching signal: instant {k + 2} ({instants[k + 1]!r}) is not after "
                   f"instant {k + 1} ({instants[k]!r})")
    try:
        ints = modes.astype(np.int64)
        integral = np.all(ints == modes.astype(float))
    except (TypeError, ValueError):
        integral = False
    if not integral or modes.dtype == bool:
        out.append(f"switching signal: modes must be integers, got {modes.tolist()!r}")
    elif np.any(ints < 1):
        out.append(f"switching signal: modes are 1-based, got {ints.min()}")
    return out


def _interval_problems(k, a, b, complete, tau_d, tau_bar_d) -> list[str]:
    length = b - a
    label = f"interval {k + 1} [{a:g}, {b:g})"
    tol = TIME_RTOL * max(1.0, abs(b))
    out = []
    if complete and tau_d is not None and length < tau_d - tol:
        out.append(f"{label} lasts {length:.6g} < tau_d = {tau_d:g}")
    if tau_bar_d is not None and length > tau_bar_d + tol:
        out.append(f"{label} lasts {length:.6g} > tau_bar_d = {tau_bar_d:g}")
    return out


def _check_random_args(n_modes, tau_d, tau_bar_d, horizon, grid) -> None:
    problems = []
    if int(n_modes) != n_modes or n_modes < 1:
        problems.append(f"n_modes: {n_modes!r} is not an integer >= 1")
    if not 0 < tau_d <= tau_bar_d:
        problems.append(f"dwell bounds: need 0 < tau_d <= tau_bar_d, got {tau_d!r}, {tau_bar_d!r}")
    if not horizon > 0:
        problems.append(f"horizon: {horizon!r} is not > 0")
    if grid is not None and not grid > 0:
        problems.append(f"grid: {grid!r} is not > 0")
    if problems:
        raise ConfigurationError(problems)


def _dwell_range(tau_d, tau_bar_d, grid):
    if not grid:
        return tau_d, tau_bar_d
    lo = math.ceil(tau_d / grid - TIME_RTOL)
    hi = math.floor(tau_bar_d / grid + TIME_RTOL)
    if hi < lo:
        raise ConfigurationError(f"no multiple of h = {grid!r} lies in "
                                 f"[tau_d, tau_bar_d] = [{tau_d!r}, {tau_bar_d!r}]")
    return lo, hi
