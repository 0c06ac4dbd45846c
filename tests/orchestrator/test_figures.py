"""The reproduction's figures show the numbers of their tables: plotted data against the
input tables (the oracle), diverged runs never drawn as a value, bounds drawn as bounds."""

import math

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from orchestrator import figures
from orchestrator.reproduce import plots

CONTROLLERS = ("U1", "U2", "exact")


def _lines(fig, prefix):
    return {line.get_gid(): line for ax in fig.axes for line in ax.get_lines()
            if (line.get_gid() or "").startswith(prefix)}


def _points():
    rows = []
    J = {"U1": [5e3, 380.0, math.inf], "U2": [5.1e3, 390.0, 2e9], "exact": [4e3, 233.0, 900.0]}
    for hist in ("own", "published"):
        for c in CONTROLLERS:
            for r, j in zip((0.95, 1.0, 1.05), J[c]):
                rows.append({"controller": c, "history": hist, "ratio": r, "J": j,
                             "stable": bool(np.isfinite(j) and j < 1e6)})
    return pd.DataFrame(rows)


def _margins():
    rows = [{"controller": c, "history": h, "margin_low": 0.2 if h == "published" else 0.004,
             "margin_high": 0.104 if h == "published" else 0.004,
             "censored_low": h == "published", "censored_high": False}
            for h in ("own", "published") for c in CONTROLLERS]
    return pd.DataFrame(rows)


def test_mismatch_cost_plots_the_table_values_and_marks_diverged_runs():
    points, dodge = _points(), 0.002
    fig = figures.mismatch_cost_figure(points, _margins(), dodge=dodge)
    FigureCanvasAgg(fig).draw()
    lines = _lines(fig, "J:")
    for k, c in enumerate(CONTROLLERS):
        for hist in ("own", "published"):
            sub = points[(points["controller"] == c) & (points["history"] == hist)]
            finite = sub[np.isfinite(sub["J"])]
            line = lines[f"J:{c}:{hist}"]
            shift = (k - 1) * dodge                    # the three controllers side by side
            np.testing.assert_allclose(line.get_xdata() - shift, finite["ratio"])
            np.testing.assert_allclose(line.get_ydata(), finite["J"])
    diverged = _lines(fig, "diverged:")
    assert set(diverged) == {"diverged:U1:own", "diverged:U1:published"}
    for line in diverged.values():
        ax = line.axes
        # drawn in axes coordinates on the top edge: it has no J value on the log axis
        x = line.get_xdata()[0]
        shown = line.get_transform().transform([[x, line.get_ydata()[0]]])[0, 1]
        top_edge = ax.transAxes.transform([[0.0, 0.965]])[0, 1]
        assert shown == pytest.approx(top_edge)
        assert line.get_ydata()[0] == pytest.approx(0.965)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert texts.count("diverged") == 2                # one label per diverged ratio
    for ax in fig.axes[::2]:                           # the J panels (strips between)
        assert ax.get_yscale() == "log"
        assert not any(math.isinf(v) for v in ax.get_ylim())


def test_mismatch_cost_draws_margins_as_intervals_and_lower_bounds_as_arrows():
    fig = figures.mismatch_cost_figure(_points(), _margins())
    intervals = _lines(fig, "margin:")
    for c in CONTROLLERS:
        np.testing.assert_allclose(intervals[f"margin:{c}:published"].get_xdata(),
                                   [0.8, 1.104])
        np.testing.assert_allclose(intervals[f"margin:{c}:own"].get_xdata(), [0.996, 1.004])
    bounds = _lines(fig, "bound:")
    assert set(bounds) == {f"bound:{c}:published:low" for c in CONTROLLERS}
    assert all(line.get_marker() == "<" for line in bounds.values())
    # no full-height vertical line at the capped end 0.8 (axvline spans y in [0, 1])
    for ax in fig.axes:
        for line in ax.get_lines():
            x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
            assert not (len(x) == 2 and np.allclose(x, 0.8) and np.allclose(y, [0, 1]))
    # the intervals live in their own strip, not on the J axis
    assert all(line.axes.get_yscale() == "linear" for line in intervals.values())


def test_mismatch_cost_without_verdicts_draws_j_only():
    points = _points().drop(columns="stable")
    fig = figures.mismatch_cost_figure(points)
    assert not _lines(fig, "unstable:") and len(_lines(fig, "J:")) == 6


def _table():
    rows = []
    for (c, d), base in {("U1", True): 326.0, ("U2", False): 780.0,
                         ("exact", True): 233.0}.items():
        rows.append({"controller": c, "dwell_knowledge": d, "discretization": "compat",
                     "h": 1e-3, "J": base * 1.13, "paper_J": 0.0})
        for h, rel in ((1e-3, 0.004), (5e-4, 0.001), (2.5e-4, 0.0)):
            rows.append({"controller": c, "dwell_knowledge": d, "discretization": "exact",
                         "h": h, "J": base * (1 + rel), "paper_J": 0.0})
    return pd.DataFrame(rows)


def test_convergence_shows_the_exact_changes_on_their_own_scale():
    table = _table()
    fig = figures.convergence_figure(table)
    ax_ex, ax_c = fig.axes[:2]
    for label, key in (("U1", ("U1", True)), ("U2 no dwell", ("U2", False)),
                       ("exact", ("exact", True))):
        ex = table[(table["controller"] == key[0]) & (table["dwell_knowledge"] == key[1])
                   & (table["discretization"] == "exact")].sort_values("h")
        line = _lines(fig, f"exact:{label}")[f"exact:{label}"]
        np.testing.assert_allclose(line.get_xdata(), ex["h"] * 1e3)
        np.testing.assert_allclose(line.get_ydata(), 100 * (ex["J"] / ex["J"].iloc[0] - 1))
        bar = next(p for p in ax_c.patches if p.get_gid() == f"compat:{label}")
        assert bar.get_width() == pytest.approx(100 * (1.13 / 1.0 - 1))
    low, high = ax_ex.get_ylim()
    assert high - low < 1.0          # the 0.4 % changes fill the panel, 13 % is elsewhere
    assert high > 0.4


def test_own_history_responses_use_a_log_axis_of_the_magnitudes():
    t = np.linspace(0, 10, 501)
    df = pd.DataFrame({"time": t, "x[1]": np.exp(2 * t) * np.cos(3 * t),
                       "x[2]": -np.exp(2 * t)})
    fig = figures.mismatch_response_figure({("U1", 0.95): df, ("U1", 1.05): df}, "m",
                                           log=True)
    FigureCanvasAgg(fig).draw()
    for ax in fig.axes:
        assert ax.get_yscale() == "log"
        labels = [tick.get_text() for tick in ax.get_yticklabels() if tick.get_text()]
        assert len(labels) >= 4
    line = _lines(fig, "abs:x[1]")["abs:x[1]"]
    np.testing.assert_allclose(line.get_ydata(), np.abs(df["x[1]"]))


def test_log_axis_labels_a_span_of_less_than_two_decades():
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.subplots()
    ax.plot([1, 2], [200.0, 900.0])
    ax.set_ylim(150, 1000)
    figures.log_axis(ax)
    FigureCanvasAgg(fig).draw()
    shown = [v for v, tick in zip(ax.get_yticks(), ax.get_yticklabels())
             if tick.get_text() and 150 <= v <= 1000]
    assert len(shown) >= 3                               # 200, 500, 1000


@pytest.mark.parametrize("key", list(plots._FIG_TITLES))
def test_figs_5_to_9_name_the_published_scheme_and_the_j_they_show(key):
    J = 367.8712
    title = plots.paper_figure_title(key, J, 1e-3)
    number = plots._FIG_TITLES[key][2]
    assert f"as the paper's Fig. {number}" in title
    assert "published scheme (compat)" in title and "h = 0.001" in title
    assert "J = 367.87 (trapezoid rule" in title
    t = np.linspace(0, 10, 11)
    fig = figures.response_figure(pd.DataFrame({"time": t, "x[1]": t, "u[1]": t}), title)
    assert fig.get_suptitle() == title
