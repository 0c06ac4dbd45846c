"""The text of ``report.md`` and of the command's summary, written from a finished
:class:`~orchestrator.reproduce.driver.Reproduction` (nothing here simulates).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import pandas as pd

from orchestrator.reproduce.formatting import fmt_value, md_table, pct
from orchestrator.reproduce.mismatch_text import margin_text, mismatch_section
from orchestrator.reproduce.plan import (
    MISMATCH_CONTROLLERS,
    PAPER_J,
    TABLE_ROWS,
    Plan,
)
from orchestrator.reproduce.tables import row_label, table_J
from swdelay.constants import HISTORIES

if TYPE_CHECKING:
    from orchestrator.reproduce.driver import Reproduction


def _table1_section(repro: Reproduction) -> str:
    plan, t = repro.plan, repro.table
    hs = plan.exact_h
    header = ["controller", "paper J", f"compat h={plan.compat_h:g}", "vs paper"] + \
        [f"exact h={h:g}" for h in hs] + ["compat vs exact (finest h)"]
    rows = []
    for key in TABLE_ROWS:
        comp = table_J(t, key, "compat", plan.compat_h)
        ex = [table_J(t, key, "exact", h) for h in hs]
        rows.append([row_label(key), fmt_value(PAPER_J[key], ".0f"), fmt_value(comp),
                     pct(comp, PAPER_J[key])]
                    + [fmt_value(v) for v in ex] + [pct(comp, ex[-1])])
    compat_err = max(abs(table_J(t, k, "compat", plan.compat_h) - PAPER_J[k]) / PAPER_J[k]
                     for k in TABLE_ROWS)
    cons = repro.consistency
    conv = []
    if len(hs) >= 2:
        for key in (("U1", True), ("U2", True)):
            a, b = table_J(t, key, "exact", hs[-2]), table_J(t, key, "exact", hs[-1])
            conv.append(f"{row_label(key)}: {abs(a - b) / b * 100:.3f} %")
    u2nd = table_J(t, ("U2", False), "compat", plan.compat_h)
    text = [
        "## 1. Table 1: the cost J of (141)",
        "",
        "`compat` is the published scheme run through the real FMU: the FMU's forward-Euler "
        "integrator (`simulation.integrator=euler`), the controllers' left-rule "
        "discretisation (`controller.discretization=compat`) and J by the scripts' "
        "trapezoid rule. `exact` is the default pipeline: the FMU integrates each piece of "
        "held input exactly, the controllers use matrix exponentials and exact input "
        "integrals, and J is integrated exactly between grid points "
        "(`SimulationResult.cost(method=\"exact\")`). The exact predictor knows the whole "
        "switching signal, so its `dwell_knowledge` entry in `table1.csv` is `True`.",
        "",
        md_table(header, rows),
        "",
        f"- **compat vs the paper**: every row is within {100 * compat_err:.2f} % of the "
        "printed Table 1 (the target was 0.5 %).",
        f"- **compat FMU pipeline vs `orchestrator.published`** (the NumPy transcription of "
        f"the MATLAB scripts): largest relative difference in J "
        f"{cons['rel_diff'].max():.2e}, largest state difference on the grid "
        f"{cons['max_abs_dx'].max():.2e}; the FMU, the compat controllers and the "
        "trapezoid J reproduce the published algorithm to rounding.",
    ]
    if conv:
        text.append(f"- **exact J converges**: relative change from h = {hs[-2]:g} to "
                    f"h = {hs[-1]:g}: " + "; ".join(conv) + " (target < 0.3 %).")
    text += [
        _accuracy_note(repro),
        _u2_no_dwell_note(u2nd, repro),
    ]
    return "\n".join(text)


def _accuracy_note(repro: Reproduction) -> str:
    """How far the published scheme at h = 1e-3 is from the converged values, and why."""
    plan, t = repro.plan, repro.table
    lam = repro.loop_gains.get("max_eig", math.nan)
    g = repro.loop_gains.get("U1", math.nan)
    return (
        f"- **accuracy of the published scheme at h = {plan.compat_h:g}**: the last column "
        "compares the published numbers with the converged exact ones. The scheme is first "
        f"order: forward Euler on open-loop unstable modes (eigenvalues up to {lam:.2f} 1/s) "
        "and left Riemann sums that read the current control as 0 and count the end point "
        "u_{k-N+n_tau} of (7) again in (4)/(12). The predictor multiplies any error of its "
        f"input integral by about |K_bar e^{{A_bar D_c}} B_bar| = {g:.0f} (see Section 3), "
        f"so one extra term h u in the sums shifts the control by about {g:.0f} h = "
        f"{g * plan.compat_h:.2f} of a control sample. " + _who_moves(repro) + " "
        "Table 1's three significant digits are therefore digits of "
        "the published scheme at h = 1e-3 rather than of the continuous-time closed loop. "
        + _ranking_sentence(t, plan))


def _who_moves(repro: Reproduction) -> str:
    plan, t = repro.plan, repro.table
    gap = {k: abs(table_J(t, k, "compat", plan.compat_h) / table_J(t, k, "exact",
                                                                      plan.exact_h[-1]) - 1)
           for k in TABLE_ROWS}
    order = sorted(gap, key=gap.get, reverse=True)
    if set(order[:2]) == {("U1", True), ("U2", True)} and \
            set(order[-2:]) == {("U2", False), ("exact", True)}:
        return ("Consistently, the rows whose sums carry the double-counted end point at "
                "every step (U1 and U2 with dwell knowledge) move most, and U2 without dwell "
                "knowledge (no (7) sum in the script) and the exact predictor move least.")
    return ("The rows move by different amounts (largest: "
            + ", ".join(f"{row_label(k)} {100 * gap[k]:.1f} %" for k in order) + ").")


def _u2_no_dwell_note(u2nd: float, repro: Reproduction) -> str:
    """The U2-without-dwell row, stated from the numbers of this run."""
    pub = repro.consistency.set_index(["controller", "dwell_knowledge"]).loc[("U2", False)]
    j_pub = float(pub["J_published"])
    head = ("- **the U2-without-dwell row**: the authors' script for this row "
            "(`U2_no_dwell_time.m`) predicts with X(t + tau) = X(t), i.e. without even the "
            "one-term sum of (7) that the other rows keep; `orchestrator.published`, a NumPy "
            f"transcription of that algorithm shipped with this package, gives J = {j_pub:.2f}, "
            "the paper's printed 781. ")
    if abs(u2nd - j_pub) <= 5e-3 * j_pub:
        return head + f"The compat FMU pipeline agrees: J = {u2nd:.2f}."
    return head + (f"**The compat FMU pipeline does not reproduce it: J = {u2nd:.2f}** "
                   f"({pct(u2nd, j_pub)} from the script).")


def _ranking_sentence(t: pd.DataFrame, plan: Plan) -> str:
    comp = {row_label(k): table_J(t, k, "compat", plan.compat_h) for k in TABLE_ROWS}
    ex = {row_label(k): table_J(t, k, "exact", plan.exact_h[-1]) for k in TABLE_ROWS}
    rank_c, rank_e = sorted(comp, key=comp.get), sorted(ex, key=ex.get)
    order = " < ".join(rank_e)
    if rank_c == rank_e:
        return f"The ranking of the controllers is the same in both: {order}."
    return (f"The ranking differs: compat {' < '.join(rank_c)}, exact {order}.")


def _theory_section(repro: Reproduction) -> str:
    th = repro.theory
    keys = [("epsilon", "epsilon (14)", "1.2509"), ("epsilon_bar", "bar epsilon (15)", "2.5018"),
            ("epsilon_star", "eps* (75)", "1.9687e-11"),
            ("epsilon_bar_star", "bar eps*", "1.9687e-11"),
            ("tau_d_star", "tau_d* (76)", "21.002"), ("tau_bar_d_star", "bar tau_d*", "21.002")]
    def fmt(v, key):
        if v is None or not math.isfinite(v):
            return "inf"
        return f"{v:.4f}" if key.startswith("tau") or v > 1e-3 else f"{v:.5g}"

    rows = [[label, fmt(th["published"][k], k), fmt(th["exact"][k], k), paper]
            for k, label, paper in keys]
    pub, ex = th["published"], th["exact"]
    return "\n".join([
        "## 2. Theorems 1 and 2: the constants",
        "",
        "`published` evaluates the constants as the authors' script does (third-order "
        "Taylor polynomial of e^{eps D}, element-wise B_i .* S_i, beta at 0.9 eps* without "
        "the division by lambda_max(S_i)); `exact` uses the paper's formulas "
        "(`controllers.theory`, method=\"exact\"). Both are in `theory.json` with the "
        "full certificates.",
        "",
        md_table(["quantity", "published", "exact", "paper"], rows),
        "",
        f"- epsilon = {pub['epsilon']:.4f} and bar epsilon = {pub['epsilon_bar']:.4f} exceed "
        f"eps* = {pub['epsilon_star']:.4g} (published; {ex['epsilon_star']:.4g} exact) by "
        f"about eleven orders of magnitude, and the minimum dwell time tau_d = "
        f"{pub['tau_d']:g} is far below tau_d* = {pub['tau_d_star']:.4f}. "
        + _conditions_sentence(pub, ex),
        _tau_star_remark(pub),
    ])


def _conditions_sentence(pub: dict, ex: dict) -> str:
    """Whether the sufficient conditions of Theorems 1 and 2 are met, in both evaluations."""
    met = {(name, key): bool(d[f"theorem{key}_holds"]) for name, d in (("published", pub),
                                                                       ("exact", ex))
           for key in (1, 2)}
    if not any(met.values()):
        return ("So the sufficient conditions of Theorems 1 and 2 are not met for this "
                "example, in the published and in the exact evaluation. The theorems then "
                "make no statement about this example, neither stability nor instability; "
                "the simulations converge nevertheless, which is the paper's point that the "
                "conditions are conservative.")
    parts = [f"Theorem {k} ({name} evaluation): {'met' if ok else 'not met'}"
             for (name, k), ok in met.items()]
    return "The sufficient conditions: " + "; ".join(parts) + "."


def _tau_star_remark(pub: dict) -> str:
    """The printed 21.002 against the 21.0002 the published evaluation gives."""
    value = pub["tau_d_star"]
    if value is None or not math.isfinite(value):
        return ""
    diff = abs(value - 21.002)
    if diff < 5e-4:
        return f"- tau_d* = {value:.4f} agrees with the paper's printed 21.002."
    return (f"- The paper prints tau_d* = 21.002; the published evaluation gives "
            f"{value:.6f} ({value:.4f} to four decimals), {diff:.4f} less. The two digit strings "
            "differ by one zero, so the printed value is most likely 21.0002 with a digit "
            "dropped; the difference changes no conclusion, since tau_d = "
            f"{pub['tau_d']:g} is far below either.")


def _figures_section(repro: Reproduction) -> str:
    captions = {
        "fig3_tau": "tau(t), the part of the prediction horizon on which the mode is known "
                    "(Fig. 3), exact U1 run",
        "fig4_sigma": "the switching signal sigma(t) of the paper (Fig. 4)",
        "fig5_U1": "X and U under U1 (Fig. 5), published scheme",
        "fig6_U2": "X and U under U2 (Fig. 6), published scheme",
        "fig7_U1_no_dwell": "U1 without dwell knowledge (Fig. 7), published scheme",
        "fig8_U2_no_dwell": "U2 without dwell knowledge (Fig. 8), published scheme",
        "fig9_exact": "the exact predictor (Fig. 9), published scheme",
        "comparison": "all controllers: |X| on a log scale, U, and J (paper, compat, exact)",
        "convergence": "left: the exact J against h relative to the finest h; right: the "
                       "published scheme's J relative to the finest exact J",
        "mismatch_responses_own": "+-5 % delay mismatch, implementable history, |X_i| on a "
                                  "log axis",
        "mismatch_responses_published": "+-5 % delay mismatch, published alignment "
                                        "(the paper's Fig. 10)",
        "mismatch_norms": "|X(t)| over the whole mismatch horizon, both alignments",
        "mismatch_cost": ("J against D/D_c with the stability verdicts and the margins "
                          "(diverged runs marked on the top edge, lower bounds as arrows)"
                          if repro.plan.margins else
                          "J against D/D_c (no stability verdicts in this plan)"),
    }
    plan = repro.plan
    lines = ["## 4. Figures", "",
             f"Figs 5-9 show the published scheme (compat, h = {plan.compat_h:g}), as the "
             "paper's figures do, and their titles give its J; the comparison uses the "
             f"exact discretisation at h = {plan.exact_h[0]:g} and the mismatch figures "
             f"the exact one at h = {plan.mismatch_h:g}. Every figure is also written as SVG.",
             ""]
    for name in repro.figures:
        lines += [f"**{name}** - {captions.get(name, name)}", "",
                  f"![{name}](figures/{name}.png)", ""]
    return "\n".join(lines)


def report_markdown(repro: Reproduction) -> str:
    """The text of ``report.md`` for a finished :class:`Reproduction`."""
    tm = repro.timings
    fast = repro.plan.name == "fast"
    bisect = (f", of which bisections {tm.get('bisection', math.nan):.0f} s"
              if repro.plan.margins else "")
    reused = (f"; {repro.reused} of them reused from an earlier call into this folder"
              if repro.reused else "")
    files = ["table1.csv", "theory.json", "mismatch.csv"]
    files += ["mismatch_margin.csv"] if repro.margins is not None else []
    files += ["stability.json"] if repro.stability is not None else []
    files += ["mismatch_signal.csv", "figures/*.png|svg", "report.html"]
    head = [
        "# Reproduction of Section 4 (Katsanikakis and Bekiaris-Liberis)",
        "",
        f"Written by `swdelay reproduce{' --fast' if fast else ''}` on the shipped `paper` "
        f"scenario in {tm.get('total', math.nan):.0f} s "
        f"(simulations {tm.get('simulations', math.nan):.0f} s{bisect}; "
        f"{len(repro.outcomes)} closed-loop runs through the plant FMU on "
        f"{repro.plan.workers} worker processes{reused})."
        + (" This is the `--fast` plan: fewer steps h, J at three mismatch points and no "
           "stability margins; run without `--fast` for the full study." if fast else ""),
        "",
        "Files: " + ", ".join(f"`{f}`" for f in files) + " and this report.",
    ]
    parts = ["\n".join(head), _table1_section(repro), _theory_section(repro),
             mismatch_section(repro)]
    if repro.stability is not None:
        from orchestrator.stability import reproduce_section

        parts.append(reproduce_section(repro.stability).rstrip("\n"))
    parts.append(_figures_section(repro))
    return "\n\n".join(parts) + "\n"


def write_report(repro: Reproduction) -> list[str]:
    """Write ``report.md`` and ``report.html`` (figures embedded); return the names."""
    from orchestrator.reproduce.html import write_html

    text = report_markdown(repro)
    (repro.out / "report.md").write_text(text)
    write_html(text, repro.out, repro.out / "report.html")
    return ["report.md", "report.html"]


def _fmt_dwell(value) -> str:
    return "n/a" if value is None else f"{value:g}"


def summary_lines(repro: Reproduction) -> list[str]:
    """What the command prints: Table 1, the check, theory headline, margins, files."""
    plan, t = repro.plan, repro.table
    fine = plan.exact_h[-1]
    lines = [f"Table 1 (J):  paper | compat h={plan.compat_h:g} | exact h={fine:g}"]
    for key in TABLE_ROWS:
        lines.append(f"  {row_label(key):<12} {PAPER_J[key]:6.0f} | "
                     f"{table_J(t, key, 'compat', plan.compat_h):9.2f} | "
                     f"{table_J(t, key, 'exact', fine):9.2f}")
    lines.append(f"compat FMU vs published algorithm: max rel. diff in J "
                 f"{repro.consistency['rel_diff'].max():.1e}")
    pub = repro.theory["published"]
    lines.append(f"theory (published): epsilon={pub['epsilon']:.4f} "
                 f"eps*={pub['epsilon_star']:.4e} tau_d*={pub['tau_d_star']:.2f}")
    if repro.margins is None:
        lines.append("delay-mismatch margins: not computed by --fast (its horizon cannot "
                     "decide the stability test near a margin); J at D/D_c = 0.95, 1, 1.05 "
                     "is in mismatch.csv; run without --fast for the margins")
    else:
        lines.append(f"delay-mismatch margins at T = {plan.mismatch_T:g} s (low / high):")
        for c in MISMATCH_CONTROLLERS:
            cells = [f"{hist}: {margin_text(repro, c, hist, -1)} / "
                     f"{margin_text(repro, c, hist, 1)}" for hist in HISTORIES]
            lines.append(f"  {c:<6} " + "; ".join(cells))
    if repro.stability is not None:
        md = repro.stability["min_dwell"]
        unstable = [f"{r['controller']} mode {r['mode']}" for r in repro.stability["frozen"]
                    if r["history"] == "own" and r["rho"] >= 1.0]
        lines.append("exact stability (h = {:g}): frozen unstable: {}; periodic minimum dwell "
                     "for bar tau_d = 3 s: U1 {}, U2 {} s".format(
                         repro.stability["h"], ", ".join(unstable) or "none",
                         _fmt_dwell(md.get("U1")), _fmt_dwell(md.get("U2"))))
    margin_file = "" if repro.margins is None else "mismatch_margin.csv, "
    stability_file = "" if repro.stability is None else "stability.json, "
    reused = f", {repro.reused} runs reused from an earlier call" if repro.reused else ""
    lines.append(f"wrote {repro.out}/report.md, report.html, table1.csv, theory.json, "
                 f"mismatch.csv, {margin_file}{stability_file}"
                 f"figures/ ({len(repro.figures)} figures) in "
                 f"{repro.timings.get('total', math.nan):.0f} s{reused}")
    return lines
