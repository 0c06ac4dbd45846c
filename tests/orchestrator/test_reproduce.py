"""`swdelay reproduce`: criterion, bisection, tables, compat rows, figures, and a --fast run."""

import json
import math
import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from orchestrator import figures
from orchestrator import reproduce as R
from orchestrator.reproduce import execution, plots
from orchestrator.results import STABLE_DECAY_RATIO, decay_ratio, is_stable
from orchestrator.signals import SwitchingSignal

#: Regression values (not an oracle): this project's compat J at h = 1e-3, pinned to catch
#: changes. The independent check is the paper's Table 1 within 0.5 % and
#: orchestrator.published to rounding.
PAPER = {("U1", True): 367.87, ("U1", False): 834.10, ("U2", True): 383.03,
         ("U2", False): 781.14, ("exact", True): 232.44}


# ----------------------------------------------------------------------------- criterion


def _trajectory(rate, T=40.0, h=0.01, wobble=0.0):
    t = np.arange(int(round(T / h)) + 1) * h
    r = np.exp(rate * t) * (1 + wobble * np.sin(7 * t))
    return t, np.column_stack([r, 0.5 * r])


def test_decay_ratio_is_exp_of_rate_times_half_horizon():
    t, x = _trajectory(-0.2)
    # windows [10, 20] and [30, 40]: max at their starts, 20 s apart
    assert decay_ratio(t, x, 40.0) == pytest.approx(math.exp(-0.2 * 20), rel=1e-9)


@pytest.mark.parametrize(("rate", "stable"), [(-0.5, True), (-0.05, True), (0.0, False),
                                              (0.01, False), (-0.02, False)])
def test_verdict_needs_a_decay_rate_above_ln2_over_half_horizon(rate, stable):
    t, x = _trajectory(rate, wobble=0.3)
    assert is_stable(t, x, 40.0) is stable
    assert (decay_ratio(t, x, 40.0) < STABLE_DECAY_RATIO) is stable


def test_a_run_that_stopped_early_is_not_stable():
    t, x = _trajectory(-1.0)
    assert decay_ratio(t[:-100], x[:-100], 40.0) == math.inf
    assert decay_ratio(t[:0], x[:0], 40.0) == math.inf


# ----------------------------------------------------------------------------- bisection


@pytest.mark.parametrize("direction", [1, -1])
@pytest.mark.parametrize("boundary", [1, 7, 37, 99, 250])
def test_find_margin_finds_the_last_stable_step(direction, boundary):
    def stable(n):
        return abs(n - 1000) < boundary

    s = R.find_margin(stable, 1000, direction, grid=range(900, 1101, 25), cap=300, tol=1)
    assert s.margin_steps == boundary - 1
    assert s.unstable_at == boundary
    assert not s.censored
    assert all(stable(n) == ok for n, ok in s.results.items())


def test_find_margin_is_censored_at_the_cap():
    s = R.find_margin(lambda n: True, 1000, 1, grid=[1025, 1050], cap=120, tol=1)
    assert s.censored and s.margin_steps == 120
    assert max(s.results) == 1120


def test_margin_is_contiguous_an_unstable_island_ends_it():
    def stable(n):  # unstable only on [1010, 1012]: the margin stops before it
        return not 1010 <= n <= 1012

    s = R.find_margin(stable, 1000, 1, grid=[1011, 1050], cap=100, tol=1)
    assert s.margin_steps == 9


def test_tolerance_and_relative_tolerance_bound_the_bracket():
    s = R.find_margin(lambda n: n < 1137, 1000, 1, cap=300, tol=10)
    assert s.unstable_at - s.margin_steps <= 10 and s.margin_steps <= 136
    r = R.find_margin(lambda n: n < 1137, 1000, 1, cap=300, tol=1, rel_tol=0.05)
    assert r.unstable_at - r.margin_steps <= max(1, int(0.05 * r.margin_steps))
    assert len(r.results) < len(R.find_margin(lambda n: n < 1137, 1000, 1, cap=300).results)


def test_rounds_with_sectioning_give_the_same_margins_in_fewer_rounds():
    bounds = {1: 1031, -1: 942}

    def make():
        return [R.MarginSearch(1000, d, range(900, 1101, 25), 300, 1) for d in (1, -1)]

    def evaluate(batch):
        return [(n < bounds[1]) if i == 0 else (n > bounds[-1]) for i, n in batch]

    one, many = make(), make()
    rounds_one = R.run_searches(one, evaluate, slots=1)
    rounds_many = R.run_searches(many, evaluate, slots=8)
    assert [s.margin_steps for s in one] == [s.margin_steps for s in many] == [30, 57]
    assert rounds_many < rounds_one


def test_bad_direction_is_rejected():
    with pytest.raises(ValueError, match="direction: 0 is not"):
        R.MarginSearch(1000, 0, [], 10)


# ----------------------------------------------------------------------------- tables


def _outcome(spec, J, stable=True):
    return R.RunOutcome(spec, "ok", J, math.nan, 0.1, stable, 0.0)


def test_table1_rows_columns_and_order():
    plan = R.FAST
    specs = R.table_specs(plan)
    table = R.table1([_outcome(s, 100.0 + i) for i, s in enumerate(reversed(specs))])
    assert list(table.columns) == R.TABLE_COLUMNS
    assert len(table) == len(R.TABLE_ROWS) * (1 + len(plan.exact_h))
    first = table.iloc[: 1 + len(plan.exact_h)]
    assert set(first["controller"]) == {"U1"} and first["dwell_knowledge"].all()
    assert list(first["discretization"]) == ["compat", "exact", "exact"]
    assert list(first["h"]) == [1e-3, 1e-3, 5e-4]
    assert set(table["paper_J"]) == {368.0, 834.0, 383.0, 781.0, 232.0}


def test_margin_table_is_nan_when_the_nominal_loop_fails():
    searches = R.margin_searches(R.FAST, 1000)
    for s in searches.values():
        s.record(s.point(50), True)
    out = R.margin_table(searches, {"U1": True, "U2": False, "exact": True})
    assert list(out.columns) == R.MARGIN_COLUMNS
    assert out.set_index(["controller", "history"]).loc[("U1", "own"), "margin_high"] == 0.05
    assert out[out["controller"] == "U2"][["margin_low", "margin_high"]].isna().all().all()


def test_nominal_mismatch_run_is_shared_by_both_histories():
    plan = R.FAST
    specs = R.mismatch_grid_specs(plan, 1000)
    nominal = [s for s in specs if s.delay_steps == 1000]
    assert {s.history for s in nominal} == {"own"}
    assert len({(s.controller, s.history, s.delay_steps) for s in specs}) == 3 * (1 + 2 * 2)
    table = R.mismatch_table([_outcome(s, 1.0) for s in specs], 1000, 1.0)
    assert len(table) == 3 * 2 * 3
    assert set(table["ratio"]) == {0.95, 1.0, 1.05}


def test_extended_signal_keeps_the_paper_and_stays_admissible():
    paper = SwitchingSignal.paper()
    sig = R.extended_signal(paper, 40.0, seed=3)
    n = len(paper.instants)
    np.testing.assert_array_equal(sig.instants[:n], paper.instants)
    np.testing.assert_array_equal(sig.modes[:n], paper.modes)
    assert sig.instants[-1] > 40.0 - 3.0
    assert sig.problems(tau_d=0.9, tau_bar_d=3.0, n_modes=3, horizon=40.0) == []
    assert sig.on_grid(1e-3)
    assert sig == R.extended_signal(paper, 40.0, seed=3)


# ------------------------------------------------------------------ compat without dwell


@pytest.mark.parametrize("controller", ["U1", "U2"])
def test_compat_no_dwell_rows_equal_the_published_algorithm(controller):
    runner = execution.Runner(R.PaperRunner(), D_c=1.0, executor="serial")
    fmu, pub = runner.run([R.PaperRun(controller, False, "compat"),        # the plant FMU
                           R.PaperRun(controller, False, "compat", published=True)])
    assert fmu.status == "ok" and pub.status == "ok"
    assert fmu.J == pytest.approx(pub.J, rel=1e-9)
    assert fmu.J == pytest.approx(PAPER[(controller, False)], rel=5e-3)


# ----------------------------------------------------------------------------- figures


def _df(T=10.0, h=0.01):
    t = np.arange(int(round(T / h)) + 1) * h
    return pd.DataFrame({"time": t, "x[1]": np.exp(-t), "x[2]": -np.exp(-t),
                         "u[1]": np.cos(t), "sigma": (1 + (t // 2) % 3).astype(int),
                         "tau": np.maximum(0, 0.9 - t % 2)})


def test_figures_have_labelled_axes_and_are_written_as_png_and_svg(tmp_path):
    df = _df()
    built = [figures.sigma_figure(df), figures.tau_figure(df, 0.9),
             figures.response_figure(df, "U1"),
             figures.mismatch_response_figure({("U1", 0.95): df, ("U1", 1.05): df}, "m"),
             figures.mismatch_norm_figure({("U1", 0.95): {"own": df}}, "n"),
             figures.comparison_figure({"U1": df, "U2 no dwell": df},
                                       {"paper": {"U1": 368, "U2 no dwell": 781}})]
    for fig in built:
        assert isinstance(fig, Figure)
        for ax in fig.axes:
            if ax.get_visible():
                assert ax.get_ylabel() or ax.get_xlabel()
    assert "[s]" in built[2].axes[-1].get_xlabel()
    paths = figures.save_figure(built[0], tmp_path / "f", "sigma")
    assert [p.suffix for p in paths] == [".png", ".svg"]
    assert all(p.stat().st_size > 1000 for p in paths)


def test_downsample_keeps_first_and_last_rows():
    df = _df(T=100.0)
    small = figures.downsample(df, 500)
    assert len(small) <= 502
    assert small["time"].iloc[0] == 0.0 and small["time"].iloc[-1] == df["time"].iloc[-1]


# ----------------------------------------------------------------------------- --fast run


@pytest.fixture(scope="module")
def fast(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    return R.reproduce(out, R.FAST, progress=False)


@pytest.mark.slow
def test_fast_run_writes_every_file(fast):
    out = fast.out
    for name in ("table1.csv", "theory.json", "mismatch.csv", "mismatch_signal.csv",
                 "report.md", "report.html"):
        assert (out / name).is_file(), name
    assert not (out / "mismatch_margin.csv").exists()        # --fast decides no margins
    assert fast.figures == list(plots.FIGURE_STEMS)
    for stem in fast.figures:
        for ext in ("png", "svg"):
            assert (out / "figures" / f"{stem}.{ext}").stat().st_size > 1000
    manifest = json.loads((out / ".swdelay-outputs.json").read_text())
    assert {"report.md", "report.html", "figures/fig5_U1.png"} <= set(manifest)


@pytest.mark.slow
def test_fast_table1_matches_the_paper_in_compat(fast):
    table = pd.read_csv(fast.out / "table1.csv")
    assert list(table.columns) == R.TABLE_COLUMNS
    compat = table[table["discretization"] == "compat"]
    assert len(compat) == 5 and (compat["h"] == 1e-3).all()
    for _, row in compat.iterrows():
        key = (row["controller"], bool(row["dwell_knowledge"]))
        assert row["J"] == pytest.approx(row["paper_J"], rel=5e-3), key    # the paper
        assert row["J"] == pytest.approx(PAPER[key], rel=1e-4), key        # regression pin
    exact = table[table["discretization"] == "exact"]
    assert sorted(set(exact["h"])) == [5e-4, 1e-3]
    assert np.isfinite(exact["J"]).all() and (exact["J"] > 0).all()


@pytest.mark.slow
def test_fast_compat_pipeline_equals_the_published_algorithm(fast):
    assert fast.consistency["rel_diff"].max() < 1e-9
    assert fast.consistency["max_abs_dx"].max() < 1e-9


@pytest.mark.slow
def test_fast_theory_json_published_values(fast):
    theory = json.loads((fast.out / "theory.json").read_text())
    keys = {"epsilon", "epsilon_bar", "epsilon_star", "epsilon_bar_star", "tau_d_star",
            "tau_bar_d_star"}
    assert keys <= set(theory["published"]) and keys <= set(theory["exact"])
    pub = theory["published"]
    # the paper's printed values (Section 4); tau_d* is printed 21.002, computed 21.0002
    assert pub["epsilon"] == pytest.approx(1.2509, abs=5e-5)
    assert pub["epsilon_bar"] == pytest.approx(2.5018, abs=5e-5)
    assert pub["epsilon_star"] == pytest.approx(1.9687e-11, rel=5e-5)
    assert pub["tau_d_star"] == pytest.approx(21.00, abs=5e-3)


@pytest.mark.slow
def test_fast_mismatch_file_has_j_and_no_undecidable_verdicts(fast):
    points = pd.read_csv(fast.out / "mismatch.csv")
    for col in ("controller", "history", "D_c", "D", "ratio", "J", "status"):
        assert col in points.columns
    assert "stable" not in points.columns and "decay_ratio" not in points.columns
    assert set(points["controller"]) == {"U1", "U2", "exact"}
    assert set(points["history"]) == {"own", "published"}
    assert set(points["ratio"].round(6)) == {0.95, 1.0, 1.05}
    assert (points["T"] == R.PAPER_T).all()
    # the nominal run is shared by both histories, and its J is Table 1's exact J at h
    table = pd.read_csv(fast.out / "table1.csv")
    for c in ("U1", "U2", "exact"):
        nominal = points[(points["controller"] == c) & np.isclose(points["ratio"], 1.0)]
        row = table[(table["controller"] == c) & table["dwell_knowledge"]
                    & (table["discretization"] == "exact") & np.isclose(table["h"], 1e-3)]
        assert nominal["J"].to_numpy() == pytest.approx([row["J"].iloc[0]] * 2, rel=1e-9)


@pytest.mark.slow
def test_fast_report_is_self_contained(fast):
    text = (fast.out / "report.md").read_text()
    for heading in ("## 1. Table 1", "## 2. Theorems 1 and 2", "## 3. Delay mismatch",
                    "## 4. Figures"):
        assert heading in text, heading
    for link in re.findall(r"\]\((figures/[^)]+)\)", text):
        assert (fast.out / link).is_file(), link
    assert "README" not in text and "docs/" not in text
    assert "mismatch_margin.csv" not in text                 # not written by --fast


@pytest.mark.slow
def test_rerun_into_the_same_folder_reuses_every_run(fast):
    again = R.reproduce(fast.out, R.FAST, progress=False)
    assert again.simulated == 0 and again.reused >= len(again.outcomes) > 0
    pd.testing.assert_frame_equal(again.table, fast.table)


# ----------------------------------------------------------------------------- report text


def _repro_with_own_margins(low, high):
    from orchestrator.reproduce.driver import Reproduction

    repro = Reproduction(out=None, plan=R.FULL, N_c=1000)
    repro.loop_gains = {"U1": 175.0, "U2": 174.6, "exact": (153.8, 197.1), "max_eig": 2.9}
    rows = [{"controller": c, "history": h, "margin_low": low if h == "own" else 0.2,
             "margin_high": high if h == "own" else 0.1}
            for c in R.MISMATCH_CONTROLLERS for h in ("own", "published")]
    repro.margins = pd.DataFrame(rows)
    return repro


def test_estimate_check_never_prints_factors_of_a_zero_margin():
    from orchestrator.reproduce.mismatch_text import _estimate_check

    text = _estimate_check(_repro_with_own_margins(0.0, 0.0))
    assert "0.00" not in text and "factors" not in text
    assert "coarser than the estimate" in text and "U1, U2, exact" in text
    ok = _estimate_check(_repro_with_own_margins(0.005, 0.005))
    ratios = [0.005 * g for g in (175.0, 174.6, (153.8 + 197.1) / 2)]   # margin / (1 / gain)
    factor = max(max(ratios), 1 / min(ratios))
    assert "agree with this estimate" in ok and f"{factor:.2f}" in ok


def test_tau_star_remark_names_both_digit_strings_only_when_they_differ():
    from orchestrator.reproduce.report import _tau_star_remark

    text = _tau_star_remark({"tau_d_star": 21.000185512, "tau_d": 0.9})
    assert "21.002" in text and "21.0002" in text and f"{21.002 - 21.000185512:.4f}" in text
    assert "agrees" in _tau_star_remark({"tau_d_star": 21.0021, "tau_d": 0.9})


def test_conditions_are_reported_as_sufficient_conditions():
    from orchestrator.reproduce.report import _conditions_sentence

    no = {"theorem1_holds": False, "theorem2_holds": False}
    assert "sufficient conditions of Theorems 1 and 2 are not met" in \
        _conditions_sentence(no, no)
    mixed = _conditions_sentence({"theorem1_holds": True, "theorem2_holds": False}, no)
    assert "Theorem 1 (published evaluation): met" in mixed
    assert "Theorem 2 (published evaluation): not met" in mixed


@pytest.mark.slow
def test_the_report_carries_the_exact_stability_section_it_was_given(fast):
    """The full plan's stability section states the analysis' own numbers (a coarse one here)."""
    from dataclasses import replace

    from orchestrator.reproduce.report import report_markdown, summary_lines
    from orchestrator.scenario import Scenario
    from orchestrator.stability import Settings, analyse

    result, _ = analyse(Scenario.load("paper"),
                        Settings(h=0.02, map_h=0.1, fine_h=0.05, margins=False,
                                 crosscheck=False, grid=(0.3, 0.9, 3.0, 6.0)))
    repro = replace(fast, stability=result)
    text = report_markdown(repro)
    assert "## 4. Exact stability of the sampled loop" in text and "## 5. Figures" in text
    unstable = [f"{r['controller']} mode {r['mode']} (rate {r['rate']:+.3f}/s)"
                for r in result["frozen"] if r["history"] == "own" and r["rho"] >= 1.0]
    assert unstable and all(item in text for item in unstable)
    (line,) = [s for s in summary_lines(repro) if s.startswith("exact stability")]
    md = result["min_dwell"]
    assert line.endswith(f"U1 {md['U1']:g}, U2 {md['U2']:g} s")
    assert "stability.json" in summary_lines(repro)[-1]
    assert "## 4. Figures" in report_markdown(fast)            # the fast plan has none
