"""Figures of the reproduction (`swdelay reproduce`): the paper's Figs 3-9 and the studies.

Every function takes plain data (DataFrames in the :class:`~orchestrator.results.SimulationResult`
layout: ``time``, ``x[i]``, ``u[i]``, ``sigma``, ``tau``, ...) and returns a
:class:`matplotlib.figure.Figure` that is not attached to pyplot; :func:`save_figure`
renders it with the Agg canvas to PNG and SVG. Nothing here runs a simulation.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import LogFormatterSciNotation, LogLocator, NullFormatter
from matplotlib.transforms import blended_transform_factory

#: File formats written by :func:`save_figure`.
FORMATS = ("png", "svg")
#: One colour per controller, used by every figure.
COLORS = {"U1": "tab:blue", "U2": "tab:orange", "exact": "tab:green"}
#: One marker per controller, so that coinciding points stay distinguishable.
MARKERS = {"U1": "o", "U2": "s", "exact": "D"}
_WIDTH = 7.5


def log_axis(ax, axis: str = "y") -> None:
    """Log scale with a labelled tick at every decade (``LogLocator``), minor ticks between.

    Where the data span less than two decades, the 2 and 5 multiples are labelled too, so
    the axis never shows a single label.
    """
    getattr(ax, f"set_{axis}scale")("log")
    which = ax.yaxis if axis == "y" else ax.xaxis
    lo, hi = (ax.get_ylim() if axis == "y" else ax.get_xlim())
    span = np.log10(hi / lo) if lo > 0 and hi > lo else 10.0
    subs = (1.0, 2.0, 5.0) if span < 2 else (1.0,)
    which.set_major_locator(LogLocator(base=10, subs=subs, numticks=12))
    which.set_major_formatter(LogFormatterSciNotation(labelOnlyBase=False,
                                                      minor_thresholds=(np.inf, np.inf)))
    which.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10), numticks=12))
    which.set_minor_formatter(NullFormatter())


def _columns(df: pd.DataFrame, prefix: str) -> list[str]:
    return [c for c in df.columns if c.startswith(prefix + "[")]


def _finish(ax, ylabel: str, legend: bool = True) -> None:
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize="small")


def save_figure(fig: Figure, directory, name: str) -> list[Path]:
    """Write ``fig`` as ``directory/name.png`` and ``directory/name.svg``.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (rendered with the Agg canvas; pyplot is never used).
    directory : path-like
        Created if missing.
    name : str
        File stem.

    Returns
    -------
    list of pathlib.Path
        The files written, PNG first.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    paths = []
    for fmt in FORMATS:
        path = directory / f"{name}.{fmt}"
        fig.savefig(path, dpi=130 if fmt == "png" else None)
        paths.append(path)
    return paths


def sigma_figure(df: pd.DataFrame, t_max: float | None = None) -> Figure:
    """The switching signal sigma(t) with its switching instants (the paper's Fig 4).

    Parameters
    ----------
    df : DataFrame
        Columns ``time`` and ``sigma``.
    t_max : float, optional
        Right end of the time axis (default: the last time).
    """
    fig = Figure(figsize=(_WIDTH, 2.8), layout="constrained")
    ax = fig.subplots()
    t, sigma = df["time"].to_numpy(), df["sigma"].to_numpy()
    switches = t[1:][np.diff(sigma) != 0]
    for ts in switches:
        ax.axvline(ts, color="k", lw=0.7, alpha=0.6)
    ax.step(t, sigma, where="post", color="tab:blue", lw=1.8, label=r"active mode $\sigma(t)$")
    ax.plot([], [], color="k", lw=0.7, label="switching instants")
    ax.set_yticks(sorted(set(int(s) for s in sigma)))
    ax.set_xlim(t[0], t_max if t_max is not None else t[-1])
    ax.set_xlabel("time t [s]")
    ax.set_title(r"Switching signal $\sigma(t)$ (Fig. 4)")
    _finish(ax, r"mode $\sigma$ [-]")
    return fig


def tau_figure(df: pd.DataFrame, tau_d: float) -> Figure:
    """tau(t) of (5)-(6): the known part of the prediction horizon (the paper's Fig 3).

    Parameters
    ----------
    df : DataFrame
        Columns ``time``, ``tau`` and ``sigma`` of a run with dwell knowledge.
    tau_d : float
        Minimum dwell time, drawn as a reference line.
    """
    fig = Figure(figsize=(_WIDTH, 3.6), layout="constrained")
    ax_tau, ax_sig = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    t = df["time"].to_numpy()
    ax_tau.plot(t, df["tau"], color="tab:red", lw=1.5, label=r"$\tau(t)$")
    ax_tau.axhline(tau_d, color="k", ls=":", lw=1, label=rf"$\tau_d$ = {tau_d:g} s")
    ax_tau.set_title(r"$\tau(t) = \max(0, \tau_0(t) + \tau_d - t)$ (Fig. 3)")
    _finish(ax_tau, r"$\tau$ [s]")
    ax_sig.step(t, df["sigma"], where="post", color="tab:blue", lw=1.2, label=r"$\sigma(t)$")
    ax_sig.set_xlabel("time t [s]")
    _finish(ax_sig, "mode [-]")
    return fig


def response_figure(df: pd.DataFrame, title: str, t_max: float | None = None) -> Figure:
    """State X(t) and control U(t) of one closed loop (the paper's Figs 5-9).

    Parameters
    ----------
    df : DataFrame
        Columns ``time``, ``x[i]``, ``u[i]``.
    title : str
        Figure title.
    t_max : float, optional
        Right end of the time axis.
    """
    fig = Figure(figsize=(_WIDTH, 4.6), layout="constrained")
    ax_x, ax_u = fig.subplots(2, 1, sharex=True)
    t = df["time"].to_numpy()
    for col in _columns(df, "x"):
        ax_x.plot(t, df[col], lw=1.4, label=f"$X_{{{col[2:-1]}}}(t)$")
    _finish(ax_x, "state X [-]")
    for col in _columns(df, "u"):
        ax_u.plot(t, df[col], lw=1.4, color="tab:purple", label=f"$U_{{{col[2:-1]}}}(t)$")
    _finish(ax_u, "control U [-]")
    ax_u.set_xlabel("time t [s]")
    ax_u.set_xlim(t[0], t_max if t_max is not None else t[-1])
    fig.suptitle(title, fontsize="medium")
    return fig


def _panel_grid(keys, width_extra=1.5):
    controllers = list(dict.fromkeys(c for c, _ in keys))
    ratios = sorted(set(r for _, r in keys))
    fig = Figure(figsize=(_WIDTH + width_extra, 2.3 * len(controllers) + 0.7),
                 layout="constrained")
    axes = fig.subplots(len(controllers), len(ratios), sharex=True, squeeze=False)
    return fig, axes, controllers, ratios


def mismatch_response_figure(runs: Mapping[tuple[str, float], pd.DataFrame], title: str,
                             t_max: float | None = None, log: bool = False) -> Figure:
    """States under delay mismatch, one panel per (controller, D/D_c) (the paper's Fig 10).

    Parameters
    ----------
    runs : mapping
        ``(controller, ratio) -> DataFrame``; the rows of the panel grid are the
        controllers, the columns the ratios D/D_c (e.g. 0.95 and 1.05).
    title : str
        Figure title.
    t_max : float, optional
        Right end of the time axes.
    log : bool
        Plot |X_i(t)| on a log axis (for responses that grow over many decades, where a
        linear axis shows only the last seconds).
    """
    fig, axes, controllers, ratios = _panel_grid(runs)
    for i, ctrl in enumerate(controllers):
        for j, ratio in enumerate(ratios):
            ax, df = axes[i, j], runs.get((ctrl, ratio))
            if df is None:
                ax.set_visible(False)
                continue
            t = df["time"].to_numpy()
            for col in _columns(df, "x"):
                name = col[2:-1]
                if log:
                    ax.plot(t, np.abs(df[col].to_numpy()), lw=1.2, gid=f"abs:{col}",
                            label=f"$|X_{{{name}}}(t)|$")
                else:
                    ax.plot(t, df[col], lw=1.2, gid=col, label=f"$X_{{{name}}}(t)$")
            ax.set_title(f"{ctrl}: true D = {ratio:g} D_c", fontsize="medium")
            ax.set_xlim(t[0], t_max if t_max is not None else t[-1])
            if log:
                log_axis(ax)
            _finish(ax, "|state| [-] (log)" if log else "state X [-]",
                    legend=(i == 0 and j == 0))
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    fig.suptitle(title)
    return fig


def mismatch_norm_figure(runs: Mapping[tuple[str, float], Mapping[str, pd.DataFrame]],
                         title: str) -> Figure:
    """|X(t)| on a log scale under delay mismatch, one curve per history alignment.

    Parameters
    ----------
    runs : mapping
        ``(controller, ratio) -> {history label -> DataFrame}``.
    title : str
        Figure title.
    """
    fig, axes, controllers, ratios = _panel_grid(runs)
    styles = {"own": "-", "published": "--"}
    for i, ctrl in enumerate(controllers):
        for j, ratio in enumerate(ratios):
            ax = axes[i, j]
            for hist, df in runs.get((ctrl, ratio), {}).items():
                t = df["time"].to_numpy()
                norm = np.linalg.norm(df[_columns(df, "x")].to_numpy(), axis=1)
                ax.semilogy(t, np.maximum(norm, 1e-300), lw=1.2, color=COLORS.get(ctrl),
                            ls=styles.get(hist, ":"), label=f'history="{hist}"')
            ax.set_title(f"{ctrl}: true D = {ratio:g} D_c", fontsize="medium")
            _finish(ax, "|X(t)| [-]", legend=(j == 0))
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    fig.suptitle(title)
    return fig


def mismatch_cost_figure(points: pd.DataFrame, margins: pd.DataFrame | None = None,
                         dodge: float = 0.002) -> Figure:
    """J against the delay ratio D/D_c, one column per history alignment.

    Finite J are drawn on a log axis; a run that did not reach t = 10 (J = inf) is drawn as
    a "diverged" marker on the top edge of the panel, at no value of J. When ``points`` has
    a ``stable`` column, runs that fail the stability criterion get a cross. The controllers
    are drawn with their own markers and shifted by ``dodge`` in D/D_c (-dodge, 0, +dodge),
    so that coinciding values stay visible. With ``margins``, a strip under each panel
    shows the stable range found by bisection per controller; a margin that is only a lower
    bound (no instability found up to the searched cap) ends in an arrow and reads ">=".

    Parameters
    ----------
    points : DataFrame
        Columns ``controller``, ``history``, ``ratio``, ``J``, optionally ``stable``.
    margins : DataFrame, optional
        Columns ``controller``, ``history``, ``margin_low``, ``margin_high`` and optionally
        ``censored_low``, ``censored_high`` (True: the margin is a lower bound).
    dodge : float
        Horizontal shift between controllers, in units of D/D_c.
    """
    histories = list(dict.fromkeys(points["history"]))
    controllers = list(dict.fromkeys(points["controller"]))
    strip = margins is not None and len(margins) > 0
    fig = Figure(figsize=(_WIDTH + 1.5, 5.6 if strip else 4.8), layout="constrained")
    grid = fig.add_gridspec(2 if strip else 1, len(histories),
                            height_ratios=[4, 1.1] if strip else [1])
    axes, strips = [], []
    for col in range(len(histories)):
        ax = fig.add_subplot(grid[0, col], sharey=axes[0] if axes else None)
        axes.append(ax)
        if strip:
            strips.append(fig.add_subplot(grid[1, col], sharex=ax))
    has_verdict = "stable" in points.columns
    for col, (ax, hist) in enumerate(zip(axes, histories)):
        sub = points[points["history"] == hist].sort_values("ratio")
        top = blended_transform_factory(ax.transData, ax.transAxes)
        for k, ctrl in enumerate(controllers):
            grp = sub[sub["controller"] == ctrl]
            shift = (k - (len(controllers) - 1) / 2) * dodge
            color, marker = COLORS.get(ctrl), MARKERS.get(ctrl, "o")
            finite = grp[np.isfinite(grp["J"].astype(float))]
            ax.plot(finite["ratio"].to_numpy() + shift, finite["J"], color=color, lw=1.0,
                    alpha=0.7, marker=marker, ms=5, mfc="none", mew=1.3,
                    gid=f"J:{ctrl}:{hist}", label=ctrl)
            if has_verdict:
                bad = finite[~finite["stable"].astype(bool)]
                ax.plot(bad["ratio"] + shift, bad["J"], "x", color=color, ms=8, mew=1.8,
                        gid=f"unstable:{ctrl}:{hist}", label="fails the stability criterion")
            inf = grp[~np.isfinite(grp["J"].astype(float))]
            if len(inf):
                ax.plot(inf["ratio"] + shift, np.full(len(inf), 0.965), marker="^", ls="none",
                        color=color, ms=8, transform=top, clip_on=False,
                        gid=f"diverged:{ctrl}:{hist}", label="diverged (J = inf, no value)")
        for r in sorted(set(sub.loc[~np.isfinite(sub["J"].astype(float)), "ratio"])):
            ax.text(r + 1.5 * dodge * len(controllers), 0.965, "diverged", transform=top,
                    ha="left", va="center", fontsize="x-small")
        ax.axvline(1.0, color="k", ls=":", lw=0.8)
        log_axis(ax)
        ax.set_title(f'history="{hist}"')
        _finish(ax, r"J over [0, 10] s [-] (log)" if col == 0 else "", legend=False)
        if strip:
            ax.tick_params(labelbottom=False)
            _margin_strip(strips[col], margins, hist, controllers, first=col == 0)
        else:
            ax.set_xlabel(r"true delay / assumed delay $D / D_c$ [-]")
    handles = {}
    for ax in axes + strips:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    fig.legend(handles.values(), handles.keys(), loc="outside lower center", ncol=3,
               fontsize="small")
    fig.suptitle("Cost J against the delay mismatch (exact discretisation)")
    return fig


def _margin_strip(ax, margins, hist, controllers, first: bool) -> None:
    """The stable range [1 - margin_low, 1 + margin_high] per controller, one row each;
    a censored end (a lower bound on the margin) is an arrow head labelled ">="."""
    rows = margins[margins["history"] == hist]
    for k, ctrl in enumerate(controllers):
        row = rows[rows["controller"] == ctrl]
        if not len(row):
            continue
        row = row.iloc[0]
        lo, hi = 1.0 - float(row["margin_low"]), 1.0 + float(row["margin_high"])
        if not (np.isfinite(lo) and np.isfinite(hi)):
            continue
        color = COLORS.get(ctrl, "grey")
        ax.plot([lo, hi], [k, k], color=color, lw=4, solid_capstyle="butt",
                gid=f"margin:{ctrl}:{hist}", label="stable range found by bisection")
        for end, side, arrow in ((lo, "low", "<"), (hi, "high", ">")):
            if bool(row.get(f"censored_{side}", False)):
                ax.plot([end], [k], marker=arrow, color=color, ms=8, ls="none",
                        gid=f"bound:{ctrl}:{hist}:{side}",
                        label="margin is a lower bound (none failed up to the cap)")
                ax.text(end, k - 0.25, "margin >=", fontsize="x-small", va="bottom",
                        ha="left" if side == "low" else "right", color=color)
            else:
                ax.plot([end, end], [k - 0.3, k + 0.3], color=color, lw=1.5)
    ax.axvline(1.0, color="k", ls=":", lw=0.8)
    ax.set_yticks(range(len(controllers)), controllers if first else [""] * len(controllers))
    ax.set_ylim(-0.9, len(controllers) - 0.4)
    ax.invert_yaxis()
    ax.set_xlabel(r"true delay / assumed delay $D / D_c$ [-]")
    ax.grid(True, axis="x", alpha=0.3)
    if first:
        ax.set_ylabel("stable\nrange", fontsize="small")


def comparison_figure(runs: Mapping[str, pd.DataFrame],
                      costs: Mapping[str, Mapping[str, float]],
                      title: str = "All controllers on the paper's example") -> Figure:
    """All controllers on one figure: |X(t)| on a log scale, U(t), and the costs J.

    Parameters
    ----------
    runs : mapping
        ``label -> DataFrame`` (``time``, ``x[i]``, ``u[i]``); labels like ``"U1"``,
        ``"U2 no dwell"``, ``"exact"`` pick the colours.
    costs : mapping
        ``series -> {label -> J}`` (e.g. the paper, compat and exact values), drawn as
        grouped horizontal bars.
    title : str
        Figure title (name the discretisation of the runs shown).
    """
    fig = Figure(figsize=(_WIDTH + 3.5, 6.0), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=[3, 1.6])
    ax_x = fig.add_subplot(grid[0, 0])
    ax_u = fig.add_subplot(grid[1, 0], sharex=ax_x)
    ax_j = fig.add_subplot(grid[:, 1])
    for label, df in runs.items():
        t = df["time"].to_numpy()
        norm = np.linalg.norm(df[_columns(df, "x")].to_numpy(), axis=1)
        style = _label_style(label)
        ax_x.semilogy(t, norm, lw=1.3, label=label, **style)
        ax_u.plot(t, df[_columns(df, "u")[0]], lw=1.1, label=label, **style)
    _finish(ax_x, "|X(t)| [-]")
    _finish(ax_u, "U(t) [-]", legend=False)
    ax_u.set_xlabel("time t [s]")
    _cost_bars(ax_j, costs)
    fig.suptitle(title)
    return fig


def _cost_bars(ax, costs: Mapping[str, Mapping[str, float]]) -> None:
    series = list(costs)
    labels = list(dict.fromkeys(k for s in series for k in costs[s]))
    height = 0.8 / max(1, len(series))
    hatches = ["", "//", ".."]
    top = 1.0
    for q, name in enumerate(series):
        pos = np.arange(len(labels)) + (q - (len(series) - 1) / 2) * height
        vals = [costs[name].get(k, np.nan) for k in labels]
        bars = ax.barh(pos, vals, height=height, label=name, hatch=hatches[q % 3],
                       color=[_label_style(k)["color"] for k in labels], edgecolor="k",
                       alpha=1.0 - 0.25 * q)
        ax.bar_label(bars, fmt="%.1f", fontsize="x-small", padding=2)
        top = max(top, np.nanmax(vals))
    ax.set_yticks(np.arange(len(labels)), labels)
    ax.invert_yaxis()
    ax.set_xlabel("J [-]")
    ax.set_xlim(0, 1.3 * top)
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(loc="lower right", fontsize="x-small")


def _label_style(label: str) -> dict:
    ctrl = label.split()[0]
    dashed = "no dwell" in label
    return {"color": COLORS.get(ctrl, "tab:gray"), "ls": "--" if dashed else "-"}


def convergence_figure(table: pd.DataFrame) -> Figure:
    """J against the step h: the exact convergence and, separately, the compat gap.

    Left: the exact discretisation, 100 (J(h) / J(finest h) - 1) % against h, on its own
    scale (its changes are far below the compat gap). Right: the published scheme (compat)
    against the finest exact J, 100 (J_compat / J_exact - 1) %, per controller.

    Parameters
    ----------
    table : DataFrame
        The Table 1 rows: ``controller``, ``dwell_knowledge``, ``discretization``, ``h``,
        ``J``, ``paper_J``.
    """
    fig = Figure(figsize=(_WIDTH + 2.5, 4.2), layout="constrained")
    ax_ex, ax_c = fig.subplots(1, 2, width_ratios=[1.6, 1])
    labels, compat_h = [], set()
    for (ctrl, dwell), grp in table.groupby(["controller", "dwell_knowledge"], sort=False):
        label = f"{ctrl}{'' if dwell else ' no dwell'}"
        style = _label_style(label)
        ex = grp[grp["discretization"] == "exact"].sort_values("h")
        ref = float(ex["J"].iloc[0])
        ax_ex.plot(ex["h"] * 1e3, 100 * (ex["J"] / ref - 1), marker=MARKERS.get(ctrl, "o"),
                   gid=f"exact:{label}",
                   label=f"{label} (J = {ref:.2f} at h = {ex['h'].iloc[0] * 1e3:g} ms)",
                   **style)
        comp = grp[grp["discretization"] == "compat"]
        if len(comp):
            gap = 100 * (float(comp["J"].iloc[0]) / ref - 1)
            compat_h.add(float(comp["h"].iloc[0]))
            ax_c.barh(len(labels), gap, color=style["color"], gid=f"compat:{label}")
            ax_c.text(max(gap, 0.0), len(labels), f" {gap:+.1f} %", va="center",
                      fontsize="small")
            labels.append(label)
    ax_ex.axhline(0.0, color="k", lw=0.8)
    ax_ex.set_xscale("log")
    steps_ms = sorted(set(table.loc[table["discretization"] == "exact", "h"] * 1e3))
    ax_ex.set_xticks(steps_ms, [f"{h:g}" for h in steps_ms])
    ax_ex.minorticks_off()
    ax_ex.set_xlabel("step h [ms] (log)")
    ax_ex.set_title("exact discretisation: J(h) / J(finest h) - 1", fontsize="medium")
    _finish(ax_ex, "relative change of J [%]")
    ax_ex.legend(loc="best", fontsize="x-small")
    ax_c.set_yticks(range(len(labels)), labels)
    ax_c.invert_yaxis()
    ax_c.axvline(0.0, color="k", lw=0.8)
    ax_c.set_xlim(right=max([1.0, *ax_c.get_xlim()]) * 1.3)
    ax_c.set_xlabel("J_compat / J_exact(finest h) - 1 [%]")
    steps = ", ".join(f"{h * 1e3:g}" for h in sorted(compat_h))
    ax_c.set_title(f"published scheme (compat, h = {steps} ms)", fontsize="medium")
    ax_c.grid(True, axis="x", alpha=0.3)
    fig.suptitle("Convergence of J in the step h")
    return fig


def downsample(df: pd.DataFrame, max_rows: int = 4000) -> pd.DataFrame:
    """Every k-th row (and the last) so that at most about ``max_rows`` rows remain."""
    step = max(1, int(np.ceil(len(df) / max_rows)))
    if step == 1:
        return df
    idx = np.unique(np.append(np.arange(0, len(df), step), len(df) - 1))
    return df.iloc[idx].reset_index(drop=True)
