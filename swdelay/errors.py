"""Exceptions shared by every layer of swdelay.

This module has no dependencies, so ``fmus``, ``controllers`` and ``orchestrator`` all
raise the same types. Messages name the offending field and give the expected and the
actual value, e.g. ``"B[2] has 3 rows; expected 2"``.
"""

from __future__ import annotations

from collections.abc import Iterable


class ConfigurationError(ValueError):
    """An invalid value or combination of values in a configuration.

    Parameters
    ----------
    problems : str or iterable of str
        One message per problem. All of them are kept in :attr:`problems` and joined,
        one per line, in the exception text, so a caller sees every mistake at once.
    """

    def __init__(self, problems: str | Iterable[str]):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        super().__init__("\n".join(self.problems))


class DimensionError(ConfigurationError):
    """Arrays whose shapes do not fit together (n states, m inputs, p modes)."""


class FMUError(RuntimeError):
    """An FMU refused a call or returned a non-OK status.

    Parameters
    ----------
    message : str
        What failed, including the FMI function and the FMU's own log lines.
    status : int, optional
        The FMI status code returned (3 = Error, 4 = Fatal).
    """

    def __init__(self, message: str, status: int | None = None):
        self.status = status
        super().__init__(message)


class SolverError(RuntimeError):
    """The convex solver failed or returned a non-optimal status.

    Parameters
    ----------
    message : str
        Which problem failed, the solver and the status it returned.
    status : str, optional
        The cvxpy status string (``"infeasible"``, ``"solver_error"``, ...).
    """

    def __init__(self, message: str, status: str | None = None):
        self.status = status
        super().__init__(message)
