"""The controller FMU's variable table: one source of names, value references and limits.

Like :mod:`fmus.variables` for the plant (the same :class:`~fmus.variables.Variable` and
value-reference rules), one table per law: a parameter exists only where the law reads
it, so a tool user sees exactly what there is to set.  The builder writes from it the C
table of ``config.h`` (with every variable's offset into the model's Float64 or Int32
storage) and the ``<ModelVariables>`` of the model description.

Integer codes
-------------
``discretization``: 1 = exact, 2 = compat; ``history``: 1 = own, 2 = published;
``use_dwell_time``: 0 or 1.  ``tau_d`` = 0 and ``true_delay`` = 0 mean "not given".
"""

from __future__ import annotations

from fmus.variables import Variable, numbered
from swdelay.constants import DISCRETIZATIONS, HISTORIES

#: The laws of the controller core (ctrl_kind in predictor.h), by their names in results.
KINDS = {"state-feedback": 0, "U1": 1, "U2": 2, "exact": 3, "single-mode": 4}
#: FMI Integer codes of the options (1-based, as the plant's integrator).
DISCRETIZATION_CODES = {name: k for k, name in enumerate(DISCRETIZATIONS, start=1)}
HISTORY_CODES = {name: k for k, name in enumerate(HISTORIES, start=1)}


def controller_variables(kind: str, n: int, m: int, p: int,
                         signal_length: int = 0) -> tuple[Variable, ...]:
    """The variables of the controller FMU of law ``kind`` in model-description order.

    Parameters
    ----------
    kind : {"U1", "U2", "exact", "state-feedback", "single-mode"}
    n, m, p : int
        States, inputs and modes, fixed in the binary.
    signal_length : int
        Entries of the exact predictor's switching-signal table (fixed in the binary).
    """
    predictor = kind != "state-feedback"
    table = [
        Variable("x", "Float64", "input", "continuous", (n,), "measured state x_{r}(t_k)"),
        Variable("sigma", "Int32", "input", "discrete", (), "mode sigma(t_k) on [t_k, t_k+1)",
                 minimum=1, maximum=p),
        Variable("u", "Float64", "output", "discrete", (m,),
                 "control u_{c}, held on [t_k, t_k+1) (u = +K x)"),
        Variable("tau", "Float64", "output", "discrete", (), "tau(t_k) of (5)-(6), seconds"),
        Variable("P", "Float64", "output", "discrete", (n,),
                 "prediction of x_{r}(t_k + D_c)"),
        Variable("A", "Float64", "parameter", "fixed", (p, n, n), "A_{i} row {r} column {c}"),
        Variable("B", "Float64", "parameter", "fixed", (p, n, m), "B_{i} row {r} column {c}"),
    ]
    if kind == "U1":
        table += [
            Variable("A_bar", "Float64", "parameter", "fixed", (n, n),
                     "average A_bar (8) row {r} column {c}"),
            Variable("B_bar", "Float64", "parameter", "fixed", (n, m),
                     "average B_bar (8) row {r} column {c}"),
            Variable("K_bar", "Float64", "parameter", "fixed", (m, n),
                     "gain K_bar (9) row {r} column {c}"),
        ]
    else:
        table.append(Variable("K", "Float64", "parameter", "fixed", (p, m, n),
                              "K_{i} row {r} column {c} (u = +K x)"))
    table.append(Variable("h", "Float64", "parameter", "fixed", (), "sample time h (> 0)"))
    if predictor:
        table += [
            Variable("delay", "Float64", "parameter", "fixed", (),
                     "D_c, the delay the controller assumes (a multiple of h)"),
            Variable("true_delay", "Float64", "parameter", "fixed", (),
                     "the plant's D for history = published (0: not given)"),
            Variable("u_history", "Float64", "parameter", "fixed", (m,),
                     "input u_{c} acting before t0"),
            Variable("discretization", "Int32", "parameter", "fixed", (),
                     "1 = exact, 2 = compat", minimum=1, maximum=len(DISCRETIZATIONS)),
            Variable("history", "Int32", "parameter", "fixed", (),
                     "1 = own outputs, 2 = published scripts' alignment", minimum=1,
                     maximum=len(HISTORIES)),
        ]
    if kind in ("U1", "U2"):
        table += [
            Variable("tau_d", "Float64", "parameter", "fixed", (),
                     "minimum dwell time tau_d (2), a multiple of h (0: not given)"),
            Variable("use_dwell_time", "Int32", "parameter", "fixed", (),
                     "1: the dwell-time logic (5)-(6); 0: tau = 0 for ever", minimum=0,
                     maximum=1),
        ]
    if kind == "single-mode":
        table.append(Variable("mode", "Int32", "parameter", "fixed", (),
                              "the fixed mode j (1-based)", minimum=1, maximum=p))
    if kind == "exact":
        if signal_length < 1:
            raise ValueError("the exact predictor needs a signal table of at least one entry")
        table += [
            Variable("signal_instants", "Float64", "parameter", "fixed", (signal_length,),
                     "switching instant {r} (ascending)"),
            Variable("signal_modes", "Int32", "parameter", "fixed", (signal_length,),
                     "mode from switching instant {r} on (1-based)", minimum=1, maximum=p),
        ]
    return numbered(table)


def storage_offsets(table: tuple[Variable, ...]) -> list[int]:
    """Offset of every variable into the model's Float64 or Int32 storage (by its type)."""
    used = {"Float64": 0, "Int32": 0}
    out = []
    for v in table:
        out.append(used[v.type])
        used[v.type] += v.size
    return out
