"""``stability.json``, the figures and ``stability.md`` of a stability analysis."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["write_json", "map_figure", "margins_figure", "markdown", "reproduce_section",
           "OUTPUTS"]

#: Files the command writes (relative to the output folder).
OUTPUTS = ("stability.json", "stability.md", "figures/stability_map.png",
           "figures/frozen_margins.png")


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_json(result: dict, path: Path) -> None:
    """Write ``result`` as strict JSON (non-finite numbers become null)."""
    text = json.dumps(_clean(result), indent=1, allow_nan=False)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _edges(grid):
    g = np.log(np.asarray(grid, dtype=float))
    mid = (g[1:] + g[:-1]) / 2
    return np.exp(np.concatenate([[g[0] - (mid[0] - g[0])], mid, [g[-1] + (g[-1] - mid[-1])]]))


def map_figure(result: dict, path: Path, box=(0.9, 3.0)) -> None:
    """Heatmaps of the worst periodic growth rate ln(rho)/period per (tau_d, bar tau_d)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    per = result["periodic"]
    grid = per["grid"]
    kinds = list(per["maps"])
    rates = {k: np.array([[np.nan if v is None else v for v in row]
                          for row in per["maps"][k]["rate"]]) for k in kinds}
    lo = min(np.nanmin(r) for r in rates.values())
    hi = max(np.nanmax(r) for r in rates.values())
    norm = TwoSlopeNorm(vcenter=0.0, vmin=min(lo, -1e-3), vmax=max(hi, 1e-3))
    fig, axes = plt.subplots(1, len(kinds), figsize=(5.2 * len(kinds), 4.6),
                             constrained_layout=True, squeeze=False)
    e = _edges(grid)
    for ax, k in zip(axes[0], kinds):
        # rows of the map are tau_d (x axis), columns bar tau_d (y axis)
        mesh = ax.pcolormesh(e, e, rates[k].T, cmap="RdBu_r", norm=norm, shading="flat")
        ax.contour(grid, grid, np.nan_to_num(rates[k].T, nan=-1.0), levels=[0.0],
                   colors="k", linewidths=1.2)
        ax.plot([box[0]], [box[1]], marker="s", mfc="none", mec="lime", ms=11, mew=2,
                label=f"paper: [{box[0]:g}, {box[1]:g}]")
        ax.axvline(box[0], color="lime", lw=0.8, ls="--")
        ax.axhline(box[1], color="lime", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("tau_d (s): controller's and signals' minimum dwell")
        ax.set_ylabel("bar tau_d (s): maximum dwell")
        ax.set_title(f"{k}: worst periodic ln(rho)/period")
        ax.legend(loc="lower right", fontsize=8)
    fig.colorbar(mesh, ax=axes[0].tolist(), label="growth rate (1/s); > 0 unstable; black: rho = 1")
    fig.suptitle(f"Worst periodic switching signal per dwell range, exact ZOH loop, "
                 f"h = {per['h']:g} (checked at h = {per['h_fine']:g})")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def margins_figure(result: dict, path: Path) -> None:
    """Frozen-mode delay-mismatch margins (percent of D_c), own and published alignment."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["frozen"]
    cap = 100 * result["settings"]["margin_cap"]
    tol = 100 * result["settings"]["margin_tol"]
    hists = sorted({r["history"] for r in rows})
    fig, axes = plt.subplots(1, len(hists), figsize=(6 * len(hists), 4.2),
                             constrained_layout=True, squeeze=False)
    for ax, hist in zip(axes[0], hists):
        sel = [r for r in rows if r["history"] == hist]
        labels = [f"{r['controller']} m{r['mode']}" for r in sel]
        y = np.arange(len(sel))
        for i, r in enumerate(sel):
            if r["margin_low"] is None:
                ax.text(0, i, f"unstable at D = D_c (rate {r['rate']:+.3f}/s)", ha="center",
                        va="center", fontsize=8, color="firebrick")
                continue
            ax.barh(i, -r["margin_low"], color="tab:blue")
            ax.barh(i, r["margin_high"], color="tab:orange")
            for v, side in ((r["margin_low"], -1), (r["margin_high"], 1)):
                text = f">={v:.2g}" if v >= cap - 1e-9 else f"{v:.2g}" if v else f"<{tol:g}"
                # inside the bar, towards zero, so long bars keep their labels on the axes
                ax.text(side * v, i, f" {text} ", ha="right" if side > 0 else "left",
                        va="center", fontsize=7)
        ax.set_yticks(y, labels)
        ax.axvline(0, color="k", lw=0.8)
        # linear, one scale per panel: own-history margins are fractions of a percent
        top = max([max(r["margin_low"], r["margin_high"]) for r in sel
                   if r["margin_low"] is not None] + [0.1])
        ax.set_xlim(-1.15 * top, 1.15 * top)
        ax.set_xlabel("stable D / D_c - 1 (%): blue shorter, orange longer delay")
        ax.set_title(f"history = {hist}")
    fig.suptitle(f"Frozen-mode delay-mismatch margins, exact ZOH loop, h = "
                 f"{result['settings']['margin_h']:g} (scan capped at {cap:g} %)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(v, nd=3):
    return "n/a" if v is None else f"{v:.{nd}g}"


def _margin_text(r, cap, tol):
    if r["margin_low"] is None:
        return "unstable at D = D_c"
    def one(v):
        if v >= cap - 1e-9:
            return f">= {v:.3g} %"
        return f"< {tol:.2g} %" if v == 0 else f"{v:.3g} %"
    return f"shorter {one(r['margin_low'])}, longer {one(r['margin_high'])}"


def reproduce_section(result: dict) -> str:
    """A short Markdown section on the exact stability analysis for the reproduce report.

    Parameters
    ----------
    result : dict
        The content of ``stability.json`` (:func:`orchestrator.stability.analyse`).
    """
    fz = result["frozen"]
    per = result["periodic"]
    th = result["theorem"]
    unstable = [f"{r['controller']} mode {r['mode']} (rate {r['rate']:+.3f}/s)" for r in fz
                if r["history"] == "own" and r["rho"] >= 1.0]
    lines = ["## Exact stability of the sampled loop", "",
             f"Lifted closed loop z_k = (x_k, u_(k-1), ..., u_(k-L)), exact ZOH discretisation "
             f"(`swdelay stability`, frozen modes at h = {result['h']:g}, map at h = "
             f"{per['h']:g}).", ""]
    lines.append("- Frozen modes (a mode kept for ever after its dwell window): "
                 + ("unstable: " + ", ".join(unstable) if unstable else "all stable") + ".")
    for k, md in per["min_dwell"].items():
        box = per["paper_box"][k]
        bar = per["largest_bar_tau_d"][k]
        val = "none on the grid" if md["value"] is None else \
            f"{'<= ' if md['censored'] else ''}{md['value']:g} s"
        lines.append(f"- {k}: worst periodic signal with dwell in [{box['tau_d']:g}, "
                     f"{box['bar_tau_d']:g}] has rho = {box['rho']:.3g} (rate "
                     f"{box['rate']:+.3f}/s); smallest stable tau_d for bar tau_d = "
                     f"{md['bar_tau_d']:g}: {val}; largest stable bar tau_d for tau_d = "
                     f"{bar['tau_d']:g}: {_fmt(bar['value'])} s"
                     + (" (grid end)" if bar["censored"] else "") + ".")
    for k, c in per["convergence"].items():
        lines.append(f"- Convergence in h ({k}): the minimum dwell reads "
                     f"{_fmt(per['min_dwell'][k]['value'])} s at h = {per['h']:g} and "
                     f"{_fmt(c['min_dwell_fine']['value'])} s at h = {per['h_fine']:g}; read "
                     "the dwell bounds to that accuracy.")
    lines.append(f"- Theorem 1's tau_d* = {th['published']['U1_tau_d_star']:.2f} s (published "
                 f"script) / {th['exact']['U1_tau_d_star']:.2f} s (paper's formula) against a "
                 f"measured periodic minimum dwell of {_fmt(result['min_dwell'].get('U1'))} s "
                 "for U1.")
    return "\n".join(lines) + "\n"


def markdown(result: dict, elapsed: float) -> str:
    """The full ``stability.md``."""
    fz, per, th, st = result["frozen"], result["periodic"], result["theorem"], result["settings"]
    cap = 100 * st["margin_cap"]
    out = ["# Exact stability analysis of the sampled closed loop", "",
           "The closed loop with the exact (ZOH) discretisation is a finite-dimensional "
           "linear system on z_k = (x_k, u_(k-1), ..., u_(k-L)) built from the controllers' "
           "own coefficient tables (`orchestrator.stability`). A frozen mode is LTI: its "
           "spectral radius rho decides stability. A periodic signal is decided by the "
           "spectral radius of its monodromy. See `docs/stability.md`.", "",
           "## Frozen modes", "",
           f"rho and rate = ln(rho)/h at h = {result['h']:g}; delay-mismatch margins (the "
           f"interval of D/D_c around 1 where rho < 1, scan capped at {cap:g} %, resolution "
           f"{100 * st['margin_tol']:g} %) at h = {st['margin_h']:g}.", "",
           "| controller | mode | rho per step | rate (1/s) | margins own | margins published |",
           "| --- | ---: | ---: | ---: | --- | --- |"]
    by = {(r["controller"], r["mode"], r["history"]): r for r in fz}
    for (c, m, hist), r in by.items():
        if hist != "own":
            continue
        pub = by.get((c, m, "published"))
        tol = 100 * st["margin_tol"]
        out.append(f"| {c} | {m} | {r['rho']:.6f} | {r['rate']:+.4f} | "
                   f"{_margin_text(r, cap, tol)} | "
                   f"{_margin_text(pub, cap, tol) if pub else 'n/a'} |")
    unstable = [r for r in fz if r["history"] == "own" and r["rho"] >= 1.0]
    out += ["", "What this says: " + (
        "a mode held for ever after its dwell window is unstable for "
        + ", ".join(f"{r['controller']} in mode {r['mode']} (+{r['rate']:.3f}/s)"
                    for r in unstable)
        + ". So the upper dwell bound bar tau_d of the example is essential, not a detail: "
          "these loops are stable only because the signal leaves those modes."
        if unstable else "every frozen mode is stable."),
        "The exact predictor's frozen rate is that of eig(Phi_s + Gamma_s K_s), the designed "
        "pole -2 as h -> 0. The own-history margins are a fraction of a percent because the "
        "predictor amplifies input-integral errors; the published alignment (which needs the "
        "true delay) survives much larger mismatches. `reproduce` bisects a finite-horizon "
        "decay test on the switched loop instead; these frozen margins are exact per mode.", "",
        "## Periodic switching", "",
        f"Family: {per['family']}. Words (modes, up to rotation): "
        + ", ".join("".join(map(str, w)) for w in per["words"])
        + f". Dwell grid (s): {', '.join(f'{g:g}' for g in per['grid'])}. Map at h = "
          f"{per['h']:g}.", "",
        "| controller | worst in paper box: rho | rate (1/s) | signal (modes; dwells s) | "
        "largest stable bar tau_d at tau_d | measured min dwell (bar tau_d) | unstable below |",
        "| --- | ---: | ---: | --- | --- | --- | --- |"]
    for k, box in per["paper_box"].items():
        sgl = box["signal"]
        bar = per["largest_bar_tau_d"][k]
        md = per["min_dwell"][k]
        val = "none" if md["value"] is None else \
            f"{'<= ' if md['censored'] else ''}{md['value']:g} s"
        bar_v = "none" if bar["value"] is None else \
            f"{'>= ' if bar['censored'] else ''}{bar['value']:g} s"
        unst = "none on the grid" if md["unstable_below"] is None else \
            f"{md['unstable_below']:g} s: {md['destabilising_signal']} (rho " \
            f"{md['destabilising_rho']:.3g})"
        out.append(f"| {k} | {box['rho']:.3g} | {box['rate']:+.3f} | "
                   f"{''.join(map(str, sgl['modes']))}; "
                   f"{', '.join(f'{d:g}' for d in sgl['dwells'])} "
                   f"| {bar_v} at {bar['tau_d']:g} s | {val} ({md['bar_tau_d']:g} s) | {unst} |")
    out += ["", "A destabilising periodic signal proves that the true minimum dwell time "
            "(over all signals, for that bar tau_d) is larger than its tau_d; a stable map "
            "cell only says no periodic signal of the family destabilises the loop, so the "
            "measured minimum dwell is a lower bound on the true one.", "",
            "## Theorem 1's conservatism", "",
            f"Theorem 1 asks tau_d >= tau_d* = {th['published']['U1_tau_d_star']:.2f} s "
            f"(published script) or {th['exact']['U1_tau_d_star']:.2f} s (the paper's "
            f"formula) for U1 (Theorem 2, U2: {th['published']['U2_tau_d_star']:.2f} / "
            f"{th['exact']['U2_tau_d_star']:.2f} s), with epsilon* = "
            f"{th['published']['epsilon_star']:.3g}. The periodic analysis finds:"]
    for k, v in result["min_dwell"].items():
        if v is None:
            out.append(f"- {k}: no stable tau_d on the grid for bar tau_d = "
                       f"{per['min_dwell'][k]['bar_tau_d']:g} s.")
        else:
            ratio = th["exact"]["U1_tau_d_star"] / v
            out.append(f"- {k}: every periodic signal with dwell in [tau_d, "
                       f"{per['min_dwell'][k]['bar_tau_d']:g}] is stable from tau_d = {v:g} s"
                       f"{' (the grid minimum)' if per['min_dwell'][k]['censored'] else ''}: "
                       f"the theorem's exact-formula bound is {ratio:.0f} times larger.")
    out += ["", "The theorem also needs epsilon (the mismatch of the modes to the average) "
            "below epsilon* ~ 2e-11, which the example misses by eleven orders of magnitude, "
            "and gives no upper dwell bound at all, while the frozen-mode analysis shows one "
            "is needed for U1 and U2.", "", "## Convergence and cost", "",
            "Each map cell's worst signal recomputed at h = "
            f"{per['h_fine']:g}:"]
    for k, c in per["convergence"].items():
        mdf, bf = c["min_dwell_fine"], c["largest_bar_tau_d_fine"]
        out.append(f"- {k}: max |rate difference| {c['max_abs_rate_diff']:.3g} 1/s over "
                   f"{c['cells']} cells, {c['verdict_changes']} stability verdicts change; "
                   f"with these signals at h = {per['h_fine']:g} the minimum dwell reads "
                   f"{_fmt(mdf['value'])} s (unstable at {_fmt(mdf['unstable_below'])} s) and "
                   f"the largest bar tau_d {_fmt(bf['value'])} s.")
    out.append("Cells near rho = 1 move with h: the map's step decides the last digit of "
               "the dwell bounds, not their order of magnitude.")
    cc = result.get("crosscheck")
    if cc:
        out += ["", "## Cross-check in the FMU co-simulation", "",
                f"`CoSimulation` with the plant FMU (exact integrator) at h = {per['h']:g}:", ""]
        for r in cc["frozen"]:
            out.append(f"- {r['controller']} mode {r['mode']} held for {r['T']:g} s: |z| grows "
                       f"at {r['rate_simulated']:+.4f}/s, the spectrum says "
                       f"{r['rate_spectral']:+.4f}/s (relative difference "
                       f"{100 * r['rel_diff']:.2f} %).")
        for r in cc["periodic"]:
            sg = r["signal"]
            out.append(f"- {r['controller']}, tau_d = {r['tau_d']:g}, modes "
                       f"{''.join(map(str, sg['modes']))} dwells "
                       f"{', '.join(f'{d:g}' for d in sg['dwells'])} s: rho = {r['rho']:.4g}, "
                       f"co-simulation over {r['T']:.0f} s: decay ratio "
                       f"{r['decay_ratio']:.3g}, is_stable = {r['is_stable']} "
                       f"({'agrees' if r['agrees'] else 'DISAGREES'}).")
    tm = result["timing"]
    out += ["", f"Wall time {elapsed:.1f} s (frozen modes {tm['frozen_s']:.1f} s, periodic "
            f"{tm['periodic_s']:.1f} s: map {per['timing']['map_s']:.1f} s, check "
            f"{per['timing']['check_s']:.1f} s; FMU cross-checks "
            f"{tm.get('crosscheck_s', 0.0):.1f} s) on a shared machine.", "",
            "Figures: `figures/stability_map.png`, `figures/frozen_margins.png`.", ""]
    return "\n".join(out)
