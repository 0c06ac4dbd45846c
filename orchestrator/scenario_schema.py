"""The schema of a scenario file: every key with its kind, and the checks of keys and kinds.

:data:`SCHEMA` is the one description of what a scenario may contain. The loader
(:mod:`orchestrator.scenario_sections`) checks a parsed file against it
(:func:`check_keys`) and the ``--set`` language (:mod:`orchestrator.overrides`) types each
override by it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from typing import Any

from swdelay.constants import INTEGRATORS as _INTEGRATOR_CODES
from swdelay.validation import Problems

AVERAGES = ("chebyshev", "mean")
INTEGRATORS = tuple(_INTEGRATOR_CODES)

#: The schema: a kind per key, a dict for a sub-table, a 1-tuple for an array of tables.
SCHEMA: dict[str, Any] = {
    "name": "str",
    "description": "str",
    "plant": {"D": "number", "x0": "array", "u_history": "array", "max_state_norm": "number",
              "modes": ({"A": "array", "B": "array"},)},
    "design": {"poles": "array", "lqr": {"Q": "array", "R": "array"}, "K": "array",
               "Q": "array", "average": "str", "norm": "norm", "A_bar": "array",
               "B_bar": "array", "K_bar": "array"},
    "controller": {"type": "str", "mode": "int", "use_dwell_time": "bool",
                   "discretization": "str", "history": "str", "delay": "number"},
    "signal": {"file": "str", "instants": "array", "modes": "array", "random": "int",
               "first_mode": "int", "tau_d": "number", "tau_bar_d": "number", "snap": "bool"},
    "simulation": {"h": "number", "T": "number", "integrator": "str", "timeout": "number"},
}


def suggest(name: str, allowed: Iterable[str], where: str = "") -> str:
    """`` (did you mean 'where.name'?)`` for the closest allowed name, or ``""``."""
    close = difflib.get_close_matches(name, list(allowed), n=1, cutoff=0.6)
    if not close:
        return ""
    return f" (did you mean {(where + '.' if where else '') + close[0]!r}?)"


def check_keys(raw: Mapping, schema: dict, where: str, problems: Problems) -> None:
    """Record unknown keys and values of the wrong TOML type, recursively."""
    for key, value in raw.items():
        path = f"{where}.{key}" if where else key
        if key not in schema:
            problems.add(f"{path}: unknown key{suggest(key, schema, where)}")
            continue
        kind = schema[key]
        if isinstance(kind, dict):
            if not isinstance(value, Mapping):
                problems.add(f"{path}: expected a table, got {value!r}")
            else:
                check_keys(value, kind, path, problems)
        elif isinstance(kind, tuple):
            if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
                problems.add(f"{path}: expected an array of tables ([[{path}]])")
                continue
            for i, table in enumerate(value):
                check_keys(table, kind[0], f"{path}[{i + 1}]", problems)
        else:
            check_kind(value, kind, path, problems)


def check_kind(value, kind: str, path: str, problems: Problems) -> None:
    numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = {"str": isinstance(value, str), "bool": isinstance(value, bool),
          "int": isinstance(value, int) and not isinstance(value, bool),
          "number": numeric, "array": isinstance(value, list) or numeric,
          "norm": numeric or isinstance(value, str)}[kind]
    if not ok:
        want = {"str": "a string", "bool": "true or false", "int": "an integer",
                "number": "a number", "array": "an array", "norm": "1, 2, 'inf' or 'fro'"}
        problems.add(f"{path}: expected {want[kind]}, got {value!r}")
