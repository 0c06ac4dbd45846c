"""summarize(): statistics and paired comparisons on hand-made records with known J."""

import numpy as np
import pytest

from orchestrator.analysis import markdown_table, summarize, variant_of
from orchestrator.store import RunStore
from swdelay.errors import ConfigurationError


def _write(store, sample, controller, dwell, J, status="ok", stable=True):
    rid = f"{controller}-{dwell}-{sample}"
    store.commit({"run_id": rid, "controller": controller, "use_dwell_time": dwell,
                  "seed": 1, "sample": sample, "status": status,
                  "J": J if status == "ok" else None, "stable": stable,
                  "pair_key": f"s{sample}", "params": {"controller.type": controller}})


@pytest.fixture()
def batch(tmp_path):
    store = RunStore(tmp_path)
    for k in range(10):
        _write(store, k, "U1", True, 100.0 + k)
        _write(store, k, "U1", False, 2 * (100.0 + k) if k < 8 else 50.0)
        _write(store, k, "U2", True, 110.0 + k, stable=k != 0)
        _write(store, k, "exact", True, 90.0 + k)
    _write(store, 10, "U2", False, None, status="diverged", stable=False)
    return tmp_path


def test_variant_names():
    assert [variant_of(c, d) for c, d in (("U1", True), ("U2", False), ("exact", False),
                                          ("U1", None))] == \
        ["U1", "U2 no dwell", "exact", "U1"]


def test_statistics_and_pairs(batch):
    s = summarize(batch)
    stats = s.stats.set_index("variant")
    assert list(stats.index) == ["U1", "U1 no dwell", "U2", "U2 no dwell", "exact"]
    j_u1 = 100.0 + np.arange(10)
    assert stats.loc["U1", "median"] == pytest.approx(np.median(j_u1))
    assert stats.loc["U1", "q05"] == pytest.approx(np.quantile(j_u1, 0.05))
    assert stats.loc["U2", "stable"] == pytest.approx(0.9)
    assert (stats.loc["U2 no dwell", "runs"], stats.loc["U2 no dwell", "ok"]) == (1, 0)
    assert np.isnan(stats.loc["U2 no dwell", "median"])
    pairs = s.pairs.set_index(["A", "B"])
    dwell = pairs.loc[("U1", "U1 no dwell")]
    assert dwell["pairs"] == 10
    assert dwell["fraction J_A < J_B"] == pytest.approx(0.8)
    assert dwell["median J_A/J_B"] == pytest.approx(0.5)
    u1u2 = pairs.loc[("U1", "U2")]
    assert u1u2["fraction J_A < J_B"] == 1.0 and u1u2["median J_A - J_B"] == -10.0
    assert ("U2", "U2 no dwell") not in pairs.index       # no finished pair
    text = (batch / "summary.md").read_text()
    assert "| U1 | U1 no dwell | 10 | 0.5 |" in text
    assert "41 runs (ok 40, diverged 1); 11 random switching signals (seed 1)." in text
    assert (batch / "paired_scatter.png").stat().st_size > 1000
    assert (batch / "runs.parquet").is_file()


def test_markdown_table_format():
    import pandas as pd

    text = markdown_table(pd.DataFrame({"a": ["x"], "b": [1.23456], "c": [np.nan]}))
    assert text.splitlines() == ["| a | b | c |", "|---|---:|---:|", "| x | 1.235 |  |"]


def test_signals_are_counted_per_seed_and_sample(tmp_path):
    store = RunStore(tmp_path)
    for seed in (1, 2):
        for k in range(2):
            store.commit({"run_id": f"{seed}-{k}", "controller": "U1", "status": "ok",
                          "J": 1.0, "seed": seed, "sample": k, "pair_key": f"{seed}{k}"})
    assert "4 runs (ok 4); 4 random switching signals (seed 1, 2)." in \
        summarize(tmp_path).markdown


def test_not_a_batch_directory(tmp_path):
    with pytest.raises(ConfigurationError, match="not a batch directory"):
        summarize(tmp_path / "nothing")
    assert not (tmp_path / "nothing").exists()


def _sweep_batch(tmp_path):
    store = RunStore(tmp_path)
    for d in (0.99, 1.0, 1.01):
        for k, ctrl in enumerate(("U1", "U2")):
            store.commit({"run_id": f"{ctrl}-{d}", "controller": ctrl, "use_dwell_time": True,
                          "status": "ok", "J": 300.0 + 100 * k + d, "stable": True,
                          "pair_key": f"p{d}", "params": {"plant.D": d,
                                                          "controller.type": ctrl}})
    return tmp_path


def test_one_box_plot_panel_per_sweep_value(tmp_path):
    from orchestrator.analysis import _panels, load_runs

    runs, unreadable = load_runs(_sweep_batch(tmp_path))
    assert unreadable == {}
    panels = _panels(runs[runs["status"] == "ok"])
    assert [title for title, _ in panels] == ["plant.D = 0.99", "plant.D = 1", "plant.D = 1.01"]
    assert all(len(grp) == 2 for _, grp in panels)
    s = summarize(tmp_path)
    assert (tmp_path / "j_distributions.png") in s.files
    assert len(s.stats) == 6             # 2 variants x 3 delays


@pytest.mark.parametrize("lo, hi, expected", [
    (300.0, 900.0, ["300", "500", "700"]),
    (150.0, 4000.0, ["200", "500", "1000", "2000"]),
    (1.0, 1e6, ["1", "10", "100", "1000", "10000", "100000", "1e+06"]),
])
def test_log_axes_carry_readable_labels_inside_the_data_range(lo, hi, expected):
    from matplotlib.figure import Figure

    from orchestrator.analysis import readable_log_axis

    fig = Figure()
    ax = fig.subplots()
    ax.set_yscale("log")
    ax.set_ylim(lo, hi)
    readable_log_axis(ax.yaxis, lo, hi)
    ticks = [t for t in ax.yaxis.get_majorticklocs() if lo * (1 - 1e-9) <= t <= hi * (1 + 1e-9)]
    labels = [ax.yaxis.get_major_formatter()(t) for t in ticks]
    assert labels == expected


def _random_batch(tmp_path, rng):
    """300 records: 4 variants x 2 delays x ~38 signals, some failed, some unstable, some
    without a verdict, two with a damaged series file, in shuffled commit order."""
    store = RunStore(tmp_path)
    rows = []
    for d in (0.99, 1.01):
        for k in range(38):
            for ctrl, dwell in (("U1", True), ("U1", False), ("U2", True), ("exact", True)):
                if len(rows) == 300:
                    break
                status = rng.choice(["ok"] * 9 + ["diverged"])
                rows.append({"run_id": f"{rng.integers(1 << 60):016x}", "controller": ctrl,
                             "use_dwell_time": dwell, "seed": 7, "sample": k,
                             "status": str(status),
                             "J": float(rng.lognormal(6, 0.5)) if status == "ok" else None,
                             "stable": [True, False, None][rng.integers(3)],
                             "pair_key": f"{d}-{k}", "params": {
                                 "plant.D": d, "controller.type": ctrl,
                                 "controller.use_dwell_time": dwell}})
    for i in rng.permutation(len(rows)):
        store.commit(rows[i], data=b"PAR1" + b"\0" * 8 + b"PAR1" if i < 2 else None)
    for i in range(2):                                  # damage the two series files
        store.series_path(rows[i]["run_id"]).write_bytes(b"torn")
    store.close()
    return tmp_path, {rows[0]["run_id"], rows[1]["run_id"]}


@pytest.mark.parametrize("scan_batch", [7, 16_384])
def test_streamed_statistics_equal_a_direct_pandas_computation(tmp_path, monkeypatch,
                                                               scan_batch):
    """Oracle: pandas on runs.parquet (groupby quantiles, pivot_table of pairs), whatever
    the size of the batches the records are streamed in."""
    import pandas as pd

    import orchestrator.analysis

    monkeypatch.setattr(orchestrator.analysis, "SCAN_BATCH", scan_batch)
    out, damaged = _random_batch(tmp_path, np.random.default_rng(3))
    s = summarize(out)
    assert set(s.unreadable) == damaged
    df = pd.read_parquet(out / "runs.parquet")
    df = df[~df["run_id"].isin(damaged)]
    df["variant"] = [variant_of(c, d) for c, d in zip(df["controller"], df["use_dwell_time"])]
    assert len(s.runs) == len(df) == 298
    for (variant, delay), grp in df.groupby(["variant", "plant.D"]):
        row = s.stats[(s.stats["variant"] == variant) & (s.stats["plant.D"] == delay)]
        assert len(row) == 1
        row = row.iloc[0]
        J = grp.loc[grp["status"] == "ok", "J"]
        assert (row["runs"], row["ok"]) == (len(grp), len(J))
        assert row["stable"] == grp["stable"].fillna(False).astype(bool).mean()
        assert row["mean"] == pytest.approx(J.mean(), rel=1e-14)
        for q in (0.05, 0.25, 0.5, 0.75, 0.95):
            name = "median" if q == 0.5 else f"q{round(q * 100):02d}"
            assert row[name] == J.quantile(q)
    wide = df[df["status"] == "ok"].pivot_table(index="pair_key", columns="variant",
                                                 values="J", aggfunc="first")
    assert len(s.pairs) == 4            # U1/U1 no dwell, U1/U2, U1/exact, U2/exact
    for _, p in s.pairs.iterrows():
        both = wide[[p["A"], p["B"]]].dropna()
        ratio = both[p["A"]] / both[p["B"]]
        assert p["pairs"] == len(both)
        assert p["median J_A/J_B"] == ratio.median()
        assert (p["q05 J_A/J_B"], p["q95 J_A/J_B"]) == (ratio.quantile(0.05),
                                                        ratio.quantile(0.95))
        assert p["fraction J_A < J_B"] == (both[p["A"]] < both[p["B"]]).mean()
        assert p["median J_A - J_B"] == (both[p["A"]] - both[p["B"]]).median()
    statuses = df["status"].value_counts()
    assert f"298 runs (ok {statuses['ok']}, diverged {statuses['diverged']}); 38 random " \
        "switching signals (seed 7)." in s.markdown
