"""Validation helpers: turn user input into checked float arrays or collect every problem.

Every helper either returns a clean value or records a message in a :class:`Problems`
collector, so that a configuration with several mistakes reports all of them at once
(``Problems.raise_if_any``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from swdelay.errors import ConfigurationError, DimensionError


class Problems:
    """Collects validation messages and raises them together.

    Examples
    --------
    >>> p = Problems()
    >>> D = p.positive(-1.0, "plant.D")
    >>> p.messages
    ['plant.D: -1.0 is not > 0']
    """

    def __init__(self) -> None:
        self.messages: list[str] = []
        self.dimension = False

    def add(self, message: str, *, dimension: bool = False) -> None:
        """Record one problem; ``dimension=True`` makes the final error a DimensionError."""
        self.messages.append(message)
        self.dimension = self.dimension or dimension

    def raise_if_any(self) -> None:
        """Raise a ConfigurationError (or DimensionError) listing every recorded problem."""
        if self.messages:
            cls = DimensionError if self.dimension else ConfigurationError
            raise cls(self.messages)

    def __bool__(self) -> bool:
        return bool(self.messages)

    def array(self, value, name: str, ndim: int, shape: Sequence[int | None] | None = None):
        """Return ``value`` as a finite float array with ``ndim`` dimensions, or None.

        Parameters
        ----------
        value : array_like
            Nested lists, tuples or an array of real numbers.
        name : str
            The field name used in messages (``"plant.modes[2].B"``).
        ndim : int
            Required number of dimensions after ``np.asarray`` (a 1-D value given where a
            row matrix is expected is promoted when ``ndim == 2`` and ``shape[0] == 1``).
        shape : sequence of int or None, optional
            Expected size along each axis; None leaves an axis free.
        """
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            self.add(f"{name}: expected an array of real numbers, got {value!r}")
            return None
        if arr.ndim == 1 and ndim == 2 and shape is not None and shape[0] == 1:
            arr = arr.reshape(1, -1)
        if arr.ndim == 0 and ndim == 1 and shape is not None and shape[0] == 1:
            arr = arr.reshape(1)
        if arr.ndim != ndim:
            self.add(f"{name}: expected {ndim} dimensions, got shape {arr.shape}", dimension=True)
            return None
        if shape is not None:
            for axis, (got, want) in enumerate(zip(arr.shape, shape)):
                if want is not None and got != want:
                    what = ("rows", "columns", "entries")[min(axis, 2)] if ndim > 1 else "entries"
                    self.add(f"{name}: {got} {what}, expected {want}", dimension=True)
                    return None
        if not np.all(np.isfinite(arr)):
            bad = tuple(int(i) + 1 for i in np.argwhere(~np.isfinite(arr))[0])
            self.add(f"{name}: entry {list(bad)} is {arr[tuple(i - 1 for i in bad)]}; "
                     "expected a finite number")
            return None
        return arr

    def number(self, value, name: str):
        """Return ``value`` as a finite float, or None after recording a problem."""
        if isinstance(value, bool):
            self.add(f"{name}: expected a number, got {value!r}")
            return None
        try:
            x = float(value)
        except (TypeError, ValueError):
            self.add(f"{name}: expected a number, got {value!r}")
            return None
        if not math.isfinite(x):
            self.add(f"{name}: {x} is not finite")
            return None
        return x

    def positive(self, value, name: str):
        """Return ``value`` as a finite float > 0, or None after recording a problem."""
        x = self.number(value, name)
        if x is not None and not x > 0:
            self.add(f"{name}: {x} is not > 0")
            return None
        return x

    def multiple_of(self, value: float, h: float, name: str, rtol: float = 1e-9):
        """Return the integer N with ``value == N * h`` (to ``rtol``), or None with a problem."""
        if value is None or h is None:
            return None
        n = round(value / h)
        if n < 1 or abs(n * h - value) > rtol * max(abs(value), h):
            lo, hi = max(n, 1) * h, (max(n, 1) + 1) * h
            self.add(f"{name}: {value!r} is not a multiple of the step h = {h!r}; "
                     f"nearest valid values are {lo:.12g} and {hi:.12g}")
            return None
        return int(n)


def check_modes(A, B, name: str = "modes") -> tuple[np.ndarray, np.ndarray]:
    """Validate the mode matrices of a switched linear system.

    Parameters
    ----------
    A : array_like, shape (p, n, n)
        State matrices A_1 .. A_p of plant (1).
    B : array_like, shape (p, n, m)
        Input matrices B_1 .. B_p.
    name : str
        Prefix used in messages.

    Returns
    -------
    A, B : ndarray
        Float arrays of shapes (p, n, n) and (p, n, m).

    Raises
    ------
    DimensionError
        Naming the first mode and matrix whose shape differs, e.g. ``"B[2] has 3 rows;
        expected 2"`` (modes are 1-based in messages).
    ConfigurationError
        For non-finite or non-numeric entries.
    """
    problems = Problems()
    A_list, B_list = list(A), list(B)
    if len(A_list) == 0:
        problems.add(f"{name}: at least one mode is required", dimension=True)
    if len(A_list) != len(B_list):
        problems.add(f"{name}: {len(A_list)} A matrices but {len(B_list)} B matrices",
                     dimension=True)
    problems.raise_if_any()
    A0 = problems.array(A_list[0], "A[1]", 2)
    problems.raise_if_any()
    n = A0.shape[0]
    if A0.shape != (n, n):
        problems.add(f"A[1] has shape {A0.shape}; expected a square matrix", dimension=True)
    B0 = problems.array(B_list[0], "B[1]", 2, (n, None))
    problems.raise_if_any()
    m = B0.shape[1]
    As = [problems.array(a, f"A[{i + 1}]", 2, (n, n)) for i, a in enumerate(A_list)]
    Bs = [problems.array(b, f"B[{i + 1}]", 2, (n, m)) for i, b in enumerate(B_list)]
    problems.raise_if_any()
    return np.stack(As), np.stack(Bs)
