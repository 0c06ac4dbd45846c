"""The plant's variable table: the one source of names, value references and limits.

The builder writes from this table the C table the generic glue reads (``config.h``:
``MODEL_VARIABLE_TABLE``, the ``VAR_*`` indices, the ``VR_*`` value references and the
limits), the ``<ModelVariables>`` of both model descriptions, and the variable list of
``documentation/index.html``; ``tests/fmu`` checks ``fmus/plant/readme.md`` against it.

Value references
----------------
FMI 2.0: every element is a scalar variable; the Real elements are numbered 0, 1, ... in
table order (arrays row-major), the Integer elements continue after the last Real one, so
no two variables share a value reference, whatever their type. FMI 3.0: one value
reference per variable (arrays included), ``time`` = 0 and the table from 1.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

from swdelay.constants import INTEGRATORS, MAX_BUFFER_LIMIT

FMI2_TYPES = {"Float64": "Real", "Int32": "Integer"}


@dataclass(frozen=True)
class Variable:
    """One variable of the plant: a scalar or an array (FMI 3) / a set of scalars (FMI 2).

    Attributes
    ----------
    name : str
        The base name (``"A"``); FMI 2 element names add 1-based indices (``"A[2,1,1]"``).
    type : {"Float64", "Int32"}
    causality : {"parameter", "input", "output"}
    variability : {"fixed", "discrete", "continuous"}
    dims : tuple of int
        Array dimensions, ``()`` for a scalar.
    description : str
        For arrays, a format string with the 1-based indices ``{i}``, ``{r}``, ``{c}``.
    vr2, vr3 : int
        FMI 2 value reference of the first element; FMI 3 value reference.
    minimum, maximum : number, optional
        Declared and enforced limits (inclusive).
    """

    name: str
    type: str
    causality: str
    variability: str
    dims: tuple[int, ...]
    description: str
    vr2: int = 0
    vr3: int = 0
    minimum: float | int | None = None
    maximum: float | int | None = None

    @property
    def size(self) -> int:
        """The number of elements."""
        out = 1
        for d in self.dims:
            out *= d
        return out

    @property
    def initial(self) -> str | None:
        """The FMI ``initial`` attribute: outputs calculated, parameters exact."""
        return {"output": "calculated", "parameter": "exact"}.get(self.causality)

    def elements(self) -> list[tuple[str, int, str]]:
        """(FMI 2 name, FMI 2 value reference, description) of every element, row-major."""
        if not self.dims:
            return [(self.name, self.vr2, self.description)]
        out = []
        for k, idx in enumerate(itertools.product(*(range(1, d + 1) for d in self.dims))):
            keys = dict(zip("irc"[-len(idx):], idx)) if len(idx) > 1 else {"r": idx[0],
                                                                            "c": idx[0]}
            name = f"{self.name}[{','.join(map(str, idx))}]"
            out.append((name, self.vr2 + k, self.description.format(**keys)))
        return out


def plant_variables(n: int, m: int, p: int) -> tuple[Variable, ...]:
    """The plant's variables in model-description order, with both value references."""
    table = [
        Variable("x", "Float64", "output", "continuous", (n,), "state x_{r}"),
        Variable("u_delayed", "Float64", "output", "discrete", (m,),
                 "input acting on the plant now, u_{c}(t - D)"),
        Variable("u", "Float64", "input", "continuous", (m,),
                 "commanded input u_{c}, held over the coming step"),
        Variable("sigma", "Int32", "input", "discrete", (), "mode on the coming step (1-based)",
                 minimum=1, maximum=p),
        Variable("D", "Float64", "parameter", "fixed", (), "input delay (> 0)"),
        Variable("max_state_norm", "Float64", "parameter", "fixed", (),
                 "divergence guard on |x|_2 (> 0)"),
        Variable("x0", "Float64", "parameter", "fixed", (n,), "initial state x_{r}(t0)"),
        Variable("u_history", "Float64", "parameter", "fixed", (m,),
                 "input u_{c} acting on [t0, t0 + D)"),
        Variable("A", "Float64", "parameter", "fixed", (p, n, n), "A_{i} row {r} column {c}"),
        Variable("B", "Float64", "parameter", "fixed", (p, n, m), "B_{i} row {r} column {c}"),
        Variable("integrator", "Int32", "parameter", "fixed", (),
                 "1 = exact (matrix exponential), 2 = explicit Euler",
                 minimum=min(INTEGRATORS.values()), maximum=max(INTEGRATORS.values())),
        Variable("max_buffer_samples", "Int32", "parameter", "fixed", (),
                 "cap on the delay-buffer length", minimum=2, maximum=MAX_BUFFER_LIMIT),
    ]
    return numbered(table)


def numbered(table: list[Variable]) -> tuple[Variable, ...]:
    """The table with both value references (see the module docstring), in table order."""
    first, vr2 = {}, 0
    for type_ in ("Float64", "Int32"):
        for v in table:
            if v.type == type_:
                first[v.name], vr2 = vr2, vr2 + v.size
    return tuple(replace(v, vr2=first[v.name], vr3=k) for k, v in enumerate(table, start=1))


def fmi2_value_references(n: int, m: int, p: int) -> dict[str, int]:
    """FMI 2 value reference of every scalar, by structured name (``"A[1,2,1]"``)."""
    return {name: vr for v in plant_variables(n, m, p) for name, vr, _ in v.elements()}


def c_table(variables: tuple[Variable, ...], prefix: str = "PLANT") -> str:
    """The C part of ``config.h`` generated from the table (indices, references, limits).

    The limits are ``<prefix>_<NAME>_MIN`` and ``_MAX`` (``PLANT_SIGMA_MIN``, ...).
    """
    lines = ["enum {"]
    lines += [f"    VAR_{v.name.upper()}," for v in variables]
    lines += ["};", f"#define MODEL_N_VARIABLES {len(variables)}", ""]
    for v in variables:
        lines.append(f"#define VR_{v.name.upper()} {v.vr2}u")
        lines.append(f"#define VR3_{v.name.upper()} {v.vr3}u")
        if v.minimum is not None:
            lines.append(f"#define {prefix}_{v.name.upper()}_MIN {v.minimum}")
            lines.append(f"#define {prefix}_{v.name.upper()}_MAX {v.maximum}")
    lines.append("#define MODEL_VARIABLE_TABLE { \\")
    for v in variables:
        dims = list(v.dims) + [0] * (3 - len(v.dims))
        lines.append(
            f'    {{"{v.name}", TYPE_{v.type.upper()}, CAUSALITY_{v.causality.upper()}, '
            f"VARIABILITY_{v.variability.upper()}, {v.vr2}u, {v.vr3}u, {len(v.dims)}u, "
            f"{{{', '.join(f'{d}u' for d in dims)}}}, {v.size}u}}, \\")
    lines.append("}")
    return "\n".join(lines)
