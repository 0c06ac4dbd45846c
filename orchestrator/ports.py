"""The loop's ports: which FMU variables are x, u, sigma and u_delayed.

:class:`PortMap` names them (defaults: the swdelay plant's ``x[i]``, ``u[i]``, ``sigma``,
``u_delayed[i]``); :func:`resolve_ports` fills in the defaults and checks the names
against the model's variables (FMI 2 scalars, or FMI 3 elements named like them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from orchestrator.fmi_glue import indexed
from swdelay.errors import ConfigurationError


@dataclass(frozen=True)
class PortMap:
    """FMU variable names of the loop's ports.

    Parameters
    ----------
    states : sequence of str, optional
        Real outputs read as x (default: every ``x[i]`` of the FMU, in index order).
    inputs : sequence of str, optional
        Real inputs set to u (default: every ``u[i]``).
    mode : str or None
        Integer (or Real) input set to sigma; ``None`` for an FMU without one
        (default ``"sigma"``).
    delayed_inputs : sequence of str or None, optional
        Outputs recorded as ``u_delayed`` (default: every ``u_delayed[i]``, if any).
    """

    states: Sequence[str] | None = None
    inputs: Sequence[str] | None = None
    mode: str | None = "sigma"
    delayed_inputs: Sequence[str] | None = None


def resolve_ports(variables, fmu_name: str, fmi_version: int, ports: PortMap) -> PortMap:
    """The ports with defaults filled in, checked against ``variables``.

    Raises ConfigurationError listing every problem: an unknown name, a wrong causality
    or type, delayed inputs not one per input, no states, FMI 3 groups not whole arrays.
    """
    names = list(variables)
    states = list(ports.states) if ports.states is not None else indexed(names, "x")
    inputs = list(ports.inputs) if ports.inputs is not None else indexed(names, "u")
    delayed = (list(ports.delayed_inputs) if ports.delayed_inputs is not None
               else indexed(names, "u_delayed"))
    mode = ports.mode
    if mode == "sigma" and mode not in variables:
        mode = None                # the default port is optional
    problems = []
    for role, group, causality in (("state", states, "output"), ("input", inputs, "input"),
                                   ("delayed input", delayed, "output"),
                                   ("mode", [mode] if mode else [], "input")):
        for name in group:
            var = variables.get(name)
            if var is None:
                problems.append(f"{role} port {name!r}: no such variable in "
                                f"{fmu_name}")
            elif var.causality != causality:
                problems.append(f"{role} port {name!r}: causality {var.causality!r}, "
                                f"expected {causality!r}")
            elif role != "mode" and var.type != "Real":
                problems.append(f"{role} port {name!r}: type {var.type}, expected Real")
    if delayed and len(delayed) != len(inputs):
        problems.append(f"delayed input ports {list(delayed)}: {len(delayed)} given for "
                        f"{len(inputs)} inputs; expected none or one per input")
    if not states:
        problems.append(f"{fmu_name}: no state outputs (x[i]); pass "
                        "ports=PortMap(states=[...])")
    if fmi_version == 3 and not problems:
        for group in (states, inputs, delayed):
            if whole_arrays(variables, group) is None:
                problems.append(f"ports {list(group)}: an FMI 3 port group must be whole "
                                "arrays, element by element in order")
    if problems:
        raise ConfigurationError(problems)
    return PortMap(tuple(states), tuple(inputs), mode, tuple(delayed))


def whole_arrays(variables, names) -> list[int] | None:
    """FMI 3: the value references of the whole arrays ``names`` are, or None."""
    vrs, k = [], 0
    while k < len(names):
        first = variables[names[k]]
        run = [v.name for v in variables.values()
               if v.valueReference == first.valueReference]
        if first.index != 0 or list(names[k:k + first.size]) != run:
            return None
        vrs.append(first.valueReference)
        k += first.size
    return vrs
