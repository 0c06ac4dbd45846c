"""The delay-mismatch section of the report: margins with their brackets and horizon
caveats, the threshold and horizon checks, the mechanism and the finding."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from orchestrator.reproduce.formatting import j_text, md_table
from orchestrator.reproduce.plan import MISMATCH_CONTROLLERS, grid_steps, mismatch_spec
from orchestrator.results import STABLE_DECAY_RATIO
from swdelay.constants import HISTORIES

if TYPE_CHECKING:
    from orchestrator.reproduce.driver import Reproduction


def margin_text(repro: Reproduction, c: str, hist: str, side: int) -> str:
    """``"0.4 %"``; ``">= 20.0 %"`` when no instability was found within the cap;
    ``"8.5 % (fails at 8.7 %)"`` when the final bracket is wider than one step."""
    search = repro.searches[(c, hist, side)]
    row = repro.margins[(repro.margins["controller"] == c) & (repro.margins["history"] == hist)]
    value = float(row["margin_low" if side < 0 else "margin_high"].iloc[0])
    if not math.isfinite(value):
        return "n/a"
    caveat = _horizon_caveat(repro, c, hist, side)
    if search.censored:
        return f">= {100 * value:.1f} %{caveat}"
    if search.unstable_at - search.stable_at > 1:
        top = 100 * search.unstable_at / search.nominal
        return f"{100 * value:.1f} % (fails at {top:.1f} %){caveat}"
    return f"{100 * value:.1f} %{caveat}"


def _horizon_caveat(repro: Reproduction, c: str, hist: str, side: int) -> str:
    """``" (T-dependent: a bracket verdict flips at T = 70 s)"`` when the horizon check
    found a bracket end of this search whose verdict changes with the longer horizon."""
    chk = repro.check
    if chk is None or not len(chk):
        return ""
    word = "low" if side < 0 else "high"
    rows = chk[(chk["controller"] == c) & (chk["history"] == hist) & (chk["side"] == word)]
    if not len(rows) or bool((rows["stable_T"] == rows["stable_check"]).all()):
        return ""
    return f" (T-dependent: a bracket verdict flips at T = {repro.plan.check_T:g} s)"


def _bracket_ratios(repro: Reproduction, c: str, hist: str, side: int):
    """Decay ratios at the last passing and the first failing delay of a search."""
    search, plan, N_c = repro.searches[(c, hist, side)], repro.plan, repro.N_c

    def ratio(distance):
        if distance is None:
            return None
        spec = mismatch_spec(plan, c, hist, search.point(distance), N_c)
        out = repro.outcomes.get(replace(spec, keep=False))
        return None if out is None else out.decay

    return ratio(search.stable_at), ratio(search.unstable_at)


def _bracket_text(repro: Reproduction, c: str, hist: str, side: int) -> str:
    ok, bad = _bracket_ratios(repro, c, hist, side)
    if ok is None:
        return "n/a"
    return f"{ok:.3g} -> " + ("none failed" if bad is None else f"{bad:.3g}")


def _threshold_note(repro: Reproduction) -> str:
    """Which margins the threshold decides (first failing point still decaying)."""
    soft, sharp = [], []
    for c in MISMATCH_CONTROLLERS:
        for hist in HISTORIES:
            for side, word in ((-1, "low"), (1, "high")):
                ok, bad = _bracket_ratios(repro, c, hist, side)
                if bad is None or ok is None:
                    continue
                (soft if bad < 1.0 else sharp).append(f"{c}/{hist}/{word}")
    text = ("**What decides each margin.** Where the first failing delay has a decay ratio "
            "above 1 the state grows there: the margin is a change from decay to growth, "
            "and the threshold's exact value hardly matters")
    text += f" ({', '.join(sharp)})." if sharp else " (none here)."
    if soft:
        text += (" Where it is still below 1 the state still decays there, only slower than "
                 f"the criterion demands, so the margin is a decay-rate margin and a weaker "
                 f"threshold would widen it ({', '.join(soft)}).")
    return text


def _jump_note(repro: Reproduction) -> str:
    """How sharply the decay ratio jumps across the unchecked brackets."""
    jumps = []
    for c in MISMATCH_CONTROLLERS:
        for hist in HISTORIES:
            if hist in repro.plan.check_histories:
                continue
            for side in (-1, 1):
                ok, bad = _bracket_ratios(repro, c, hist, side)
                if ok and bad is not None:
                    jumps.append(bad / ok)
    if not jumps:
        return ""
    return (f" The other brackets are not re-run: across them the decay ratio jumps by a "
            f"factor {min(jumps):.1f} or more within one bracket (table above).")


def _horizon_text(repro: Reproduction) -> list[str]:
    """The horizon check: verdicts at T and at check_T for every bracket end."""
    chk, plan = repro.check, repro.plan
    if chk is None or not len(chk):
        return ["", "**Horizon check.** Not run in this plan (the `--fast` horizon is short, "
                "so its verdicts near a margin are indicative only)."]
    T, Tc = plan.mismatch_T, plan.check_T

    def cell(ratio, ok):
        return f"{ratio:.3g} ({'stable' if ok else 'fails'})"

    rows = [[r.controller, r.history, r.side, f"{r.ratio:.3f}", cell(r.decay_T, r.stable_T),
             cell(r.decay_check, r.stable_check)] for r in chk.itertuples()]
    agree = chk["stable_T"] == chk["stable_check"]
    text = [
        "",
        f"**Horizon check.** Both ends of the final brackets of the "
        f"{'/'.join(plan.check_histories)} searches were run again with "
        f"T = {Tc:g} s (windows [{Tc / 4:g}, {Tc / 2:g}] and [{0.75 * Tc:g}, {Tc:g}]); "
        f"{int(agree.sum())} of {len(chk)} verdicts are the same." + _jump_note(repro),
        "",
        md_table(["controller", "history", "side", "D/D_c", f"decay ratio, T = {T:g} s",
                   f"decay ratio, T = {Tc:g} s"], rows),
    ]
    if not agree.all():
        bad = chk[~agree]
        which = ", ".join(f"{r.controller}/{r.history}/{r.side} at {r.ratio:.3f}"
                          for r in bad.itertuples())
        text += ["", f"Where the verdicts differ ({which}) the loop is close to neutral: "
                 "over tens of seconds the growth of the switched loop depends on the mode "
                 "sequence inside the windows, so a longer horizon can turn a slow decay into "
                 "a slow growth or back. Those margins are known only to within the spread "
                 "of such points; the others are not affected."]
    return text


def _mismatch_grid_table(repro: Reproduction) -> str:
    m = repro.mismatch
    plan, N_c = repro.plan, repro.N_c
    grid = [n / N_c for n in grid_steps(plan, N_c)]
    rows = []
    for c in MISMATCH_CONTROLLERS:
        for hist in HISTORIES:
            sub = m[(m["controller"] == c) & (m["history"] == hist)]
            cells = []
            for r in grid:
                hit = sub[np.isclose(sub["ratio"], r)]
                if not len(hit):
                    cells.append("")
                    continue
                J = float(hit["J"].iloc[0])
                ok = bool(hit["stable"].iloc[0]) if "stable" in hit else True
                cells.append(f"{j_text(J)}{'' if ok else ' (unstable)'}")
            rows.append([c, hist] + cells)
    return md_table(["controller", "history"] + [f"D/D_c={r:g}" for r in grid], rows)


def _mismatch_findings(repro: Reproduction) -> list[str]:
    mg = repro.margins.set_index(["controller", "history"])
    lines = []
    for c in MISMATCH_CONTROLLERS:
        own, pub = mg.loc[(c, "own")], mg.loc[(c, "published")]
        lines.append(
            f"- **{c}**: implementable (`own`) low {margin_text(repro, c, 'own', -1)}, "
            f"high {margin_text(repro, c, 'own', 1)}; published alignment "
            f"low {margin_text(repro, c, 'published', -1)}, "
            f"high {margin_text(repro, c, 'published', 1)}"
            + _compare(own, pub) + ".")
    return lines


def _compare(own, pub) -> str:
    ratios = []
    for side in ("margin_low", "margin_high"):
        a, b = float(own[side]), float(pub[side])
        if math.isfinite(a) and math.isfinite(b) and a > 0:
            ratios.append(b / a)
    if not ratios:
        return ""
    span = f"{min(ratios):.0f}" if round(min(ratios)) == round(max(ratios)) else \
        f"{min(ratios):.0f} to {max(ratios):.0f}"
    return (f"; the published alignment's margins are {span} times the implementable ones "
            "(lower bounds where marked >=)")


def _estimate_check(repro: Reproduction) -> str:
    """Compare the implementable margins with the estimate 1 / |K e^{A D_c} B|."""
    g = repro.loop_gains
    mg = repro.margins.set_index(["controller", "history"])
    est = {"U1": 1 / g["U1"], "U2": 1 / g["U2"], "exact": 1 / float(np.mean(g["exact"]))}
    margins = {(c, side): float(mg.loc[(c, "own"), side]) for c in est
               for side in ("margin_low", "margin_high")}
    zero = sorted({c for (c, _), v in margins.items() if not v > 0})
    if zero:
        tol = 100 * repro.plan.bisection_tol
        return ("This run's bisection resolution (" + f"{tol:g} % of D_c) is coarser than "
                "the estimate: the implementable margin of " + ", ".join(zero) + " is 0 to "
                "that resolution, so the estimate cannot be compared with it here.")
    ratios = [v / est[c] for (c, _), v in margins.items()]
    if all(0.5 <= r <= 2.0 for r in ratios):
        return ("The implementable margins found by bisection agree with this estimate "
                f"within a factor {max(max(ratios), 1 / min(ratios)):.2f}: the cause is the "
                "strongly unstable open loop (e^{A D_c} is large) with a long delay, not the "
                "averaging, and the exact predictor shares it.")
    return ("The implementable margins found by bisection differ from this estimate by "
            f"factors {min(ratios):.2g} .. {max(ratios):.2g}, so it explains their order "
            "of magnitude only.")


def _finding(repro: Reproduction) -> str:
    """The headline of the mismatch study, from the margins of this run."""
    mg = repro.margins.set_index(["controller", "history"])
    own = [float(mg.loc[(c, "own"), side]) for c in ("U1", "U2")
           for side in ("margin_low", "margin_high")]
    pub = {side: [float(mg.loc[(c, "published"), side]) for c in ("U1", "U2")]
           for side in ("margin_low", "margin_high")}
    censored = {side: [repro.searches[(c, "published", d)].censored for c in ("U1", "U2")]
                for side, d in (("margin_low", -1), ("margin_high", 1))}

    def span(side):
        lo, hi = min(pub[side]), max(pub[side])
        text = f"{100 * lo:.1f} %" if abs(hi - lo) < 1e-12 else \
            f"{100 * lo:.1f} .. {100 * hi:.1f} %"
        return (">= " if all(censored[side]) else "") + text

    flipped = [f"{c}/{word}" for c in ("U1", "U2") for d, word in ((-1, "low"), (1, "high"))
               if _horizon_caveat(repro, c, "published", d)]
    caveat = (f" (horizon-dependent: the bracket verdict of {', '.join(flipped)} flips at "
              f"T = {repro.plan.check_T:g} s, see the horizon check)" if flipped else "")
    lead = ("The paper's \"about +-7 %\" (U1 and U2) is not what an implementable "
            "controller achieves here." if max(own) < 0.07 else
            "An implementable controller keeps at least the paper's \"about +-7 %\" here.")
    return ("**Finding.** " + lead + " With the published alignment, which "
            f"needs the true delay, U1 and U2 tolerate true delays shorter by {span('margin_low')} "
            f"and longer by {span('margin_high')}{caveat} (stability criterion above; on the "
            "short-delay side J over [0, 10] grows steeply, see the table below). With "
            "their own history, the only implementable choice, they tolerate "
            + (f"{100 * min(own):.1f} %" if abs(max(own) - min(own)) < 5e-4 else
               f"{100 * min(own):.1f} .. {100 * max(own):.1f} %") + " either way"
            + (" (to this plan's coarse resolution: the first failing delays are in the "
               "margin table)" if _coarse(repro, "own") else "") + "."
            + _five_percent(repro))


def _coarse(repro: Reproduction, hist: str) -> bool:
    return any(s.unstable_at is not None and s.unstable_at - s.stable_at > 1
               for (c, h, _), s in repro.searches.items() if h == hist and c != "exact")


def _five_percent(repro: Reproduction) -> str:
    """J at -5 % and +5 % with the published alignment against nominal (the paper's Fig 10)."""
    m = repro.mismatch
    parts = []
    for c in ("U1", "U2"):
        sub = m[(m["controller"] == c) & (m["history"] == "published")]
        nom = sub[np.isclose(sub["ratio"], 1.0)]["J"]
        lo = sub[np.isclose(sub["ratio"], 0.95)]["J"]
        hi = sub[np.isclose(sub["ratio"], 1.05)]["J"]
        if len(nom) and len(lo) and len(hi):
            n = float(nom.iloc[0])
            parts.append(f"{c} J = {float(lo.iloc[0]):.0f} at -5 % and "
                         f"{float(hi.iloc[0]):.0f} at +5 % against {n:.0f} nominal "
                         f"({float(lo.iloc[0]) / n:.0f} and {float(hi.iloc[0]) / n:.1f} times)")
    if not parts:
        return ""
    sel = m[(m["history"] == "published") & m["controller"].isin(["U1", "U2"])
            & (np.isclose(m["ratio"], 0.95) | np.isclose(m["ratio"], 1.05))]
    verdict = ("the loop stays stable, as the paper says" if sel["stable"].all() else
               "the loop does not pass the stability criterion at every one of these points")
    return (f" At the paper's +-5 % (Fig. 10), with the published alignment {verdict}; "
            "the cost is: " + "; ".join(parts) + ".")


def _mechanism(repro: Reproduction) -> list[str]:
    g = repro.loop_gains
    if not g:
        return []
    ex = g["exact"]
    return [
        "",
        "**Why the implementable margin is so small.** With its own history the "
        "controller's input sum assumes that the controls of [t - D_c, t] act on the plant "
        "during [t, t + D_c]; with a true delay D the ones that do are those of "
        "[t - D, t - D + D_c]. Integrating the difference by parts, its largest part is "
        "-(D - D_c) e^{A D_c} B u(t - D_c), so the control acquires a self-loop "
        "u(t) ~ -(D - D_c) K e^{A D_c} B u(t - D_c) + ...: a delayed loop with gain "
        "|D - D_c| |K e^{A D_c} B|, which cannot be stable once that gain exceeds 1. Here "
        f"|K_bar e^{{A_bar D_c}} B_bar| = {g['U1']:.1f} (U1), "
        f"|(1/p) sum_i K_i e^{{A_i D_c}} B_i| = {g['U2']:.1f} (U2) and "
        f"|K_i e^{{A_i D_c}} B_i| = {min(ex):.1f} .. {max(ex):.1f} over the modes (exact "
        f"predictor), i.e. a mismatch of about 1/{g['U1']:.0f} = {100 / g['U1']:.2f} % of "
        f"D_c (U1), {100 / g['U2']:.2f} % (U2), {100 / max(ex):.2f} .. {100 / min(ex):.2f} % "
        "(exact). " + _estimate_check(repro) + " The published alignment reads exactly "
        "the controls that act on [t, t + D_c], so this term does not appear; what is left "
        "is a timing error of the horizon, which the loop tolerates far better (for "
        "shorter true delays J grows steeply instead, e.g. the J column at D/D_c = 0.95 "
        "below).",
        "",
        _finding(repro),
    ]


def _alignments(repro: Reproduction) -> list[str]:
    plan, N_c = repro.plan, repro.N_c
    return [
        f"The controllers assume D_c = {N_c * plan.mismatch_h:g} (N_c = {N_c} steps of h = "
        f"{plan.mismatch_h:g}); the plant's true delay is D = n h. U1 and U2 (with dwell "
        "knowledge) and the exact predictor run in the exact discretisation with two "
        "alignments of the stored controls:",
        "",
        "- `history=\"own\"`: the sums use the controller's own outputs over [t - D_c, t] "
        "(implementable: the controller does not know D);",
        "- `history=\"published\"`: the alignment of the published robustness scripts: the "
        "sums read the controls that reach the plant during [t, t + D_c], i.e. the ones "
        "computed during [t - D, t - D + D_c]. It needs the true delay, so it is a "
        "reproduction device, not an implementable controller.",
    ]


def _fast_mismatch_section(repro: Reproduction) -> str:
    """The mismatch section of a plan without verdicts: J only, and why."""
    return "\n".join([
        "## 3. Delay mismatch (J only)",
        "",
        *_alignments(repro),
        "",
        "**No stability verdicts or margins in this plan.** The verdict compares |x| over "
        "the last and the second quarter of a long horizon; near a margin the loop is close "
        "to neutral and the full plan needs T = 40 s, checked at 70 s, where one bracket "
        "still flips. A short horizon would print margins that the full run contradicts, "
        "so `--fast` reports only J over the paper's [0, 10] (the paper's Fig. 10 "
        "experiment), which does not depend on a horizon beyond 10 s. Run without "
        "`--fast` for the margins.",
        "",
        "J over [0, 10] at the grid points:",
        "",
        _mismatch_grid_table(repro),
    ])


def mismatch_section(repro: Reproduction) -> str:
    if not repro.plan.margins:
        return _fast_mismatch_section(repro)
    plan, N_c = repro.plan, repro.N_c
    sig = repro.out / "mismatch_signal.csv"
    n_sw = max(0, sum(1 for _ in sig.open()) - 2) if sig.is_file() else 0
    tol = max(1, int(round(plan.bisection_tol * N_c)))
    rel = (f" or {100 * plan.bisection_rel:g} % of the margin, whichever is larger"
           if plan.bisection_rel else "")
    T = plan.mismatch_T
    return "\n".join([
        "## 3. Delay mismatch",
        "",
        *_alignments(repro),
        "",
        f"**Horizon and signal.** Each run lasts T = {T:g} s. The paper's signal ends at "
        "t = 14.173 with mode 1 for ever, which would turn the last part of the run into a "
        "single-mode test; instead, after 14.173 it is continued by a random dwell-"
        f"admissible signal (dwell times uniform on [0.9, 3] s in whole steps, each new mode "
        f"uniform among the other two, seed {plan.seed}; {n_sw} switches in total, written "
        "to `mismatch_signal.csv`). On [0, 10] it is the paper's signal, so the J in "
        "`mismatch.csv` (always J over [0, 10], comparable with Table 1) is the paper's "
        "experiment.",
        "",
        f"**Stability criterion.** A run is stable when max |x(t)| over [{0.75 * T:g}, {T:g}] "
        f"is below {STABLE_DECAY_RATIO:g} times max |x(t)| over "
        f"[{0.25 * T:g}, {0.5 * T:g}] (and the "
        "FMU's divergence guard |x| <= 1e10 never fired). Why it is sound: the closed loop "
        "is linear, so once the response to the initial condition has passed, |x(t)| "
        "behaves like c e^{lambda t} with lambda the growth rate of the switched delay "
        f"system; the ratio is then about e^{{lambda T/2}}. The first quarter of the "
        "horizon is skipped, so transients do not decide; the windows are maxima over "
        f"{T / 4:g} s (several switches and many periods of the loop's oscillations), so "
        "a phase of an oscillation or a single switch does not decide either. Requiring a "
        f"factor {STABLE_DECAY_RATIO:g} over {T / 2:g} s asks for a decay rate of at least "
        f"ln 2 / {T / 2:g} = {math.log(2) / (T / 2):.3f} 1/s: sustained or slowly "
        "growing oscillations count as unstable (the paper's \"instability or very poor "
        "performance\"). The `decay_ratio` column of `mismatch.csv` is the measured ratio; "
        "the table below gives it at both ends of each final bracket, and the paragraph "
        "after it says which margins the threshold decides.",
        "",
        f"**Margins at T = {T:g} s** (bisection on whole steps, from the nominal delay "
        f"outwards; resolution "
        f"{tol} step(s) = {100 * tol / N_c:.1f} % of D_c{rel}; a margin is the largest "
        "relative shortfall or excess for which the loop passes the criterion with every "
        "point closer to nominal passing too; \">=\" means no instability was found up "
        f"to {100 * plan.margin_cap:.0f} %):",
        "",
        md_table(["controller", "history", "margin_low", "margin_high",
                   "decay ratio at bracket (low side)", "decay ratio at bracket (high side)"],
                  [[c, hist, margin_text(repro, c, hist, -1), margin_text(repro, c, hist, 1),
                    _bracket_text(repro, c, hist, -1), _bracket_text(repro, c, hist, 1)]
                   for c in MISMATCH_CONTROLLERS for hist in HISTORIES]),
        "",
        _threshold_note(repro),
        *_horizon_text(repro),
        "",
        *_mismatch_findings(repro),
        "- The paper reports that the largest delay perturbation before \"instability or "
        "very poor performance\" is about +-7 % (for U1 and U2, obtained with its published "
        "alignment).",
        *_mechanism(repro),
        "",
        "J over [0, 10] at the grid points:",
        "",
        _mismatch_grid_table(repro),
    ])
