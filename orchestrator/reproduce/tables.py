"""The tables of the reproduction: Table 1, the compat consistency check, the mismatch
points, the theorem constants and the loop gains of the mismatch mechanism.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from orchestrator.reproduce.plan import (
    MISMATCH_CONTROLLERS,
    PAPER_J,
    TABLE_COLUMNS,
    TABLE_ROWS,
)
from swdelay.constants import HISTORIES

if TYPE_CHECKING:
    from orchestrator.reproduce.execution import RunOutcome



def table1(outcomes: Iterable[RunOutcome]) -> pd.DataFrame:
    """``table1.csv``: one row per Table 1 configuration, discretisation and step."""
    rows = [{"controller": o.spec.controller, "dwell_knowledge": o.spec.dwell,
             "discretization": o.spec.discretization, "h": o.spec.h, "J": o.J,
             "paper_J": PAPER_J[(o.spec.controller, o.spec.dwell)]}
            for o in outcomes]
    order = {key: i for i, key in enumerate(TABLE_ROWS)}
    df = pd.DataFrame(rows, columns=TABLE_COLUMNS)
    df["_row"] = [order[(c, d)] for c, d in zip(df["controller"], df["dwell_knowledge"])]
    df["_disc"] = (df["discretization"] == "exact").astype(int)
    df = df.sort_values(["_row", "_disc", "h"], ascending=[True, True, False])
    return df.drop(columns=["_row", "_disc"]).reset_index(drop=True)


def consistency(compat: Mapping[tuple[str, bool], RunOutcome],
                published: Mapping[tuple[str, bool], RunOutcome]) -> pd.DataFrame:
    """Compat pipeline (real FMU) against :mod:`orchestrator.published`, per row.

    ``published`` holds the outcomes of the ``published`` runs (their whole DataFrame).

    Returns
    -------
    DataFrame
        ``controller, dwell_knowledge, J_fmu, J_published, rel_diff, max_abs_dx`` (the
        state difference on the recorded grid points).
    """
    rows = []
    for key in TABLE_ROWS:
        out, pub = compat[key], published[key]
        df = out.df
        idx = np.rint(df["time"].to_numpy() / out.spec.h).astype(int)
        x_fmu = df[[c for c in df.columns if c.startswith("x[")]].to_numpy()
        x_pub = pub.df[[c for c in pub.df.columns if c.startswith("x[")]].to_numpy()
        dx = float(np.max(np.abs(x_fmu - x_pub[idx])))
        rows.append({"controller": key[0], "dwell_knowledge": key[1], "J_fmu": out.J,
                     "J_published": pub.J, "rel_diff": abs(out.J - pub.J) / pub.J,
                     "max_abs_dx": dx})
    return pd.DataFrame(rows)


def mismatch_table(outcomes: Iterable[RunOutcome], N_c: int, D_c: float,
                   verdicts: bool = True) -> pd.DataFrame:
    """``mismatch.csv``: every mismatch run (the nominal one under both histories).

    Without ``verdicts`` (a plan whose horizon cannot decide them) the ``stable`` and
    ``decay_ratio`` columns are left out rather than filled with undecidable values.
    """
    rows = []
    for o in outcomes:
        s = o.spec
        hists = HISTORIES if s.delay_steps == N_c else (s.history,)
        for hist in hists:
            rows.append({"controller": s.controller, "history": hist, "D_c": D_c,
                         "D": round(s.delay_steps * s.h, 12),
                         "ratio": round(s.delay_steps / N_c, 12), "J": o.J,
                         "stable": o.stable, "decay_ratio": o.decay, "status": o.status,
                         "h": s.h, "T": s.T})
    df = pd.DataFrame(rows)
    order = {c: i for i, c in enumerate(MISMATCH_CONTROLLERS)}
    df["_c"] = df["controller"].map(order)
    df = df.sort_values(["_c", "history", "ratio"]).drop(columns="_c")
    if not verdicts:
        df = df.drop(columns=["stable", "decay_ratio"])
    return df.drop_duplicates(["controller", "history", "D"]).reset_index(drop=True)



def theory_constants(scenario) -> dict:
    """Theorem 1 and 2 constants, ``{"published": {...}, "exact": {...}}``.

    Each entry has ``epsilon``, ``epsilon_bar``, ``epsilon_star``, ``epsilon_bar_star``,
    ``tau_d_star``, ``tau_bar_d_star``, whether the conditions hold, and the full
    certificates under ``theorem1`` and ``theorem2``.
    """
    from controllers.theory import certificate_u1, certificate_u2

    A, B, K = scenario.plant.A, scenario.plant.B, scenario.gains()
    A_bar, B_bar, K_bar = scenario.averages(K)
    Q = np.array(scenario.design.Q, dtype=float)
    sc = scenario.signal_config
    kw = {"delay": scenario.plant.D, "tau_d": sc.tau_d, "tau_d_max": sc.tau_bar_d}
    out = {}
    for method in ("published", "exact"):
        c1 = certificate_u1(A, B, K, A_bar, B_bar, K_bar, Q, method=method, **kw)
        c2 = certificate_u2(A, B, K, Q, method=method, **kw)
        out[method] = {"epsilon": c1.epsilon, "epsilon_bar": c2.epsilon,
                       "epsilon_star": c1.epsilon_star, "epsilon_bar_star": c2.epsilon_star,
                       "tau_d_star": c1.tau_d_star, "tau_bar_d_star": c2.tau_d_star,
                       "tau_d": sc.tau_d, "theorem1_holds": c1.holds,
                       "theorem2_holds": c2.holds, "theorem1": c1.to_dict(),
                       "theorem2": c2.to_dict()}
    return out



def loop_gains(scenario) -> dict:
    """|K e^{A D_c} B| per controller: the gain of the mismatch term of the prediction.

    U1: K_bar e^{A_bar D_c} B_bar; U2: (1/p) sum_i K_i e^{A_i D_c} B_i; exact: the range of
    K_i e^{A_i D_c} B_i over the modes (its gain and prediction follow the true modes);
    ``max_eig``: the largest real part of an eigenvalue of the A_i.
    """
    from scipy.linalg import expm

    A, B, K = scenario.plant.A, scenario.plant.B, scenario.gains()
    A_bar, B_bar, K_bar = scenario.averages(K)
    D = scenario.controller_delay
    per_mode = [K[i] @ expm(A[i] * D) @ B[i] for i in range(len(A))]
    return {"U1": float(np.linalg.norm(K_bar @ expm(A_bar * D) @ B_bar, 2)),
            "U2": float(np.linalg.norm(sum(per_mode) / len(per_mode), 2)),
            "exact": tuple(float(np.linalg.norm(g, 2)) for g in per_mode),
            "max_eig": float(max(np.linalg.eigvals(a).real.max() for a in A))}



def row_label(key: tuple[str, bool]) -> str:
    return key[0] + ("" if key[1] else " no dwell")


def table_J(table: pd.DataFrame, key, disc: str, h: float) -> float:
    sel = table[(table["controller"] == key[0]) & (table["dwell_knowledge"] == key[1])
                & (table["discretization"] == disc) & np.isclose(table["h"], h)]
    return float(sel["J"].iloc[0]) if len(sel) else math.nan

