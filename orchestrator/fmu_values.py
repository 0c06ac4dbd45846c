"""Start values of an FMU: checked against the model description, applied, defaults.

``variables`` is the name -> variable mapping of :class:`orchestrator.cosim.CoSimulation`
(FMI 2 scalars, or FMI 3 elements named like them by :func:`orchestrator.fmi_glue.elements`).
:func:`plant_from_values` reads the swdelay plant's A, B and D back from such values for
a result's metadata.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from orchestrator.fmi_glue import INDEXED
from swdelay.errors import ConfigurationError


def settable(var) -> bool:
    """Whether a start value may be given for ``var`` (FMI 2 rules of causality/initial)."""
    if var.variability == "constant" or var.causality in ("independent", "calculatedParameter"):
        return False
    if var.causality in ("parameter", "input"):
        return True
    return var.initial in ("exact", "approx")


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, bool) and math.isfinite(float(value))


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) or (
        isinstance(value, float) and value.is_integer())


def parse_start(var):
    """The declared start value of ``var`` as a Python value of its type."""
    if var.type == "Real":
        return float(var.start)
    if var.type in ("Integer", "Enumeration"):
        return int(var.start)
    if var.type == "Boolean":
        return var.start in (True, "true", "1", 1)
    return var.start


def check_start_values(variables, fmu_name: str, start_values: Mapping[str, object]) -> None:
    """Raise ConfigurationError listing every unknown or non-settable name, or bad value."""
    problems = []
    for name, value in start_values.items():
        var = variables.get(name)
        if var is None:
            close = [n for n in variables if n.split("[")[0] == name.split("[")[0]]
            hint = f" (e.g. {close[0]!r})" if close else ""
            problems.append(f"start value {name!r}: no such variable in {fmu_name}{hint}")
        elif not settable(var):
            problems.append(f"start value {name!r}: causality {var.causality!r}, "
                            f"variability {var.variability!r} cannot be set")
        elif var.type in ("Real",) and not _is_real(value):
            problems.append(f"start value {name!r}: expected a real number, got {value!r}")
        elif var.type in ("Integer", "Enumeration") and not _is_int(value):
            problems.append(f"start value {name!r}: expected an integer, got {value!r}")
    if problems:
        raise ConfigurationError(problems)


def default_start_values(variables) -> dict[str, object]:
    """Start values declared in the model description (parameters and inputs)."""
    return {name: parse_start(var) for name, var in variables.items()
            if var.start is not None and settable(var)}


def apply_start_values(fmu, variables, fmi_version: int,
                       start_values: Mapping[str, object]) -> None:
    """Set checked start values on an instantiated fmpy slave, one call per type."""
    if fmi_version == 3:
        _apply_fmi3(fmu, variables, start_values)
        return
    groups: dict[str, tuple[list[int], list]] = {}
    for name, value in start_values.items():
        var = variables[name]
        vrs, vals = groups.setdefault(var.type, ([], []))
        vrs.append(var.valueReference)
        vals.append(value)
    setters = {"Real": fmu.setReal, "Integer": fmu.setInteger,
               "Enumeration": fmu.setInteger, "Boolean": fmu.setBoolean,
               "String": fmu.setString}
    for kind, (vrs, vals) in groups.items():
        if kind == "Real":
            vals = [float(v) for v in vals]
        elif kind in ("Integer", "Enumeration"):
            vals = [int(v) for v in vals]
        setters[kind](vrs, vals)


def _apply_fmi3(fmu, variables, start_values) -> None:
    """Set whole arrays: the given elements over the start values of the others."""
    arrays: dict[int, list] = {}
    for name, value in start_values.items():
        var = variables[name]
        if var.valueReference not in arrays:
            arrays[var.valueReference] = [
                parse_start(v) for v in variables.values()
                if v.valueReference == var.valueReference]
        arrays[var.valueReference][var.index] = value
    for vr, values in arrays.items():
        kind = next(v.type for v in variables.values() if v.valueReference == vr)
        if kind == "Real":
            fmu.setFloat64([vr], [float(v) for v in values])
        else:
            fmu.setInt32([vr], [int(v) for v in values])


def plant_from_values(values: Mapping[str, object], n: int, m: int) -> dict | None:
    """A, B, D of the swdelay plant from ``A[i,r,c]``, ``B[i,r,c]``, ``D`` values, if any."""
    entries: dict[str, dict[tuple[int, ...], float]] = {"A": {}, "B": {}}
    for name, value in values.items():
        match = INDEXED.match(name)
        if match and match["base"] in entries:
            idx = tuple(int(i) for i in match["idx"].split(","))
            if len(idx) == 3:
                entries[match["base"]][idx] = float(value)
    if "D" not in values or not entries["A"] or not entries["B"]:
        return None
    p = max(i for i, _, _ in entries["A"])
    A, B = np.zeros((p, n, n)), np.zeros((p, n, m))
    try:
        for (i, r, c), v in entries["A"].items():
            A[i - 1, r - 1, c - 1] = v
        for (i, r, c), v in entries["B"].items():
            B[i - 1, r - 1, c - 1] = v
    except IndexError:
        return None
    return {"A": A.tolist(), "B": B.tolist(), "D": float(values["D"])}
