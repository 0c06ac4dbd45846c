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


def test_not_a_batch_directory(tmp_path):
    with pytest.raises(ConfigurationError, match="not a batch directory"):
        summarize(tmp_path / "nothing")
    assert not (tmp_path / "nothing").exists()
