"""The durable store: atomic writes, completion records, summary table, lock."""

import hashlib
import os
import re
import subprocess
import sys

import pandas as pd
import pyarrow.parquet as pq
import pytest

from orchestrator.store import (
    SUMMARY_COLUMNS,
    RunStore,
    atomic_write,
    parquet_footer_ok,
    summary_frame,
)
from swdelay.errors import ConfigurationError


def _record(run_id, status="ok", **extra):
    rec = {"run_id": run_id, "status": status, "J": 1.5 if status == "ok" else None,
           "controller": "U1", "use_dwell_time": True, "seed": 1, "sample": 0,
           "params": {"plant.D": 1.0, "controller.type": "U1"}}
    rec.update(extra)
    return rec


def test_atomic_write_failure_keeps_old_content_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "a.txt"
    atomic_write(target, lambda p: p.write_text("old"))

    def broken(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="No space"):
        atomic_write(target, lambda p: p.write_text("new"))
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_atomic_write_error_in_writer_removes_temp(tmp_path):
    def writer(p):
        p.write_text("partial")
        raise RuntimeError("killed mid-write")

    with pytest.raises(RuntimeError, match="mid-write"):
        atomic_write(tmp_path / "b.parquet", writer)
    assert list(tmp_path.iterdir()) == []


def test_commit_and_read_back(tmp_path):
    store = RunStore(tmp_path)
    stored = store.commit(_record("r1", J=float("nan")))
    assert stored["J"] is None          # NaN is stored as null
    back = store.read_record("r1")
    assert back["status"] == "ok" and back["series"] is None
    assert back["params"] == {"plant.D": 1.0, "controller.type": "U1"}
    assert back["use_dwell_time"] is True
    with pytest.raises(ConfigurationError, match="status: 'weird'"):
        store.commit(_record("r2", status="weird"))


def test_commit_many_is_one_transaction_and_converts_like_commit(tmp_path):
    import numpy as np

    store = RunStore(tmp_path)
    numpy_typed = _record("n", J=np.float64(2.5), seed=np.int64(3), use_dwell_time=np.bool_(False),
                          stable=True, max_state_norm=float("inf"))
    plain = _record("p", J=2.5, seed=3, use_dwell_time=False, stable=True,
                    max_state_norm=float("inf"))
    store.commit_many([(numpy_typed, None), (plain, None)])
    n, p = store.read_record("n"), store.read_record("p")
    assert {k: v for k, v in n.items() if k != "run_id"} == \
        {k: v for k, v in p.items() if k != "run_id"}
    assert (n["J"], n["seed"], n["use_dwell_time"], n["max_state_norm"]) == \
        (2.5, 3, False, float("inf"))
    with pytest.raises(ConfigurationError, match="status: 'weird'"):
        store.commit_many([(_record("a"), None), (_record("b", status="weird"), None)])
    assert store.read_record("a") is None and store.count() == 2     # none of the two


def _parquet_bytes(tmp_path, rows=200):
    path = tmp_path / "src.parquet"
    pd.DataFrame({"time": range(rows), "x[1]": [0.5] * rows}).to_parquet(path)
    return path.read_bytes()


def test_series_are_sharded_and_carry_size_and_sha256(tmp_path):
    store = RunStore(tmp_path / "b")
    data = _parquet_bytes(tmp_path)
    rid = "ab" + "0" * 62
    row = store.commit(_record(rid), data)
    assert row["series"] == f"runs/ab/{rid}.parquet"
    assert row["series_size"] == len(data)
    assert row["series_sha256"] == hashlib.sha256(data).hexdigest()
    assert store.series_path(rid).read_bytes() == data
    assert store.completion() == ({rid: "ok"}, {})


@pytest.mark.parametrize("damage, reason", [
    (lambda p, d: p.write_bytes(d[: len(d) // 2]), r"has \d+ bytes; the record says \d+"),
    (lambda p, d: p.write_bytes(b""), "has 0 bytes; the record says"),
    (lambda p, d: p.unlink(), "series file missing"),
])
def test_truncated_empty_or_missing_series_make_a_run_incomplete(tmp_path, damage, reason):
    store = RunStore(tmp_path / "b")
    data = _parquet_bytes(tmp_path)
    store.commit(_record("r1"), data)
    store.commit(_record("r2"), data)
    damage(store.series_path("r1"), data)
    done, damaged = store.completion()
    assert done == {"r2": "ok"} and list(damaged) == ["r1"]
    assert re.search(reason, damaged["r1"])
    assert store.read_record("r1") is None and set(store.records()) == {"r2"}


def test_a_flipped_byte_passes_the_footer_check_and_fails_verify(tmp_path):
    store = RunStore(tmp_path / "b")
    data = bytearray(_parquet_bytes(tmp_path))
    store.commit(_record("r1"), bytes(data))
    data[len(data) // 3] ^= 0xFF
    store.series_path("r1").write_bytes(bytes(data))
    assert store.completion() == ({"r1": "ok"}, {})
    assert store.completion(verify=True) == ({}, {"r1": "series file sha256 differs from "
                                                  "the record"})


def test_footer_check_on_real_and_torn_files(tmp_path):
    good = tmp_path / "g.parquet"
    good.write_bytes(_parquet_bytes(tmp_path))
    assert parquet_footer_ok(good) == ""
    torn = tmp_path / "t.parquet"
    torn.write_bytes(good.read_bytes()[:-3])
    assert parquet_footer_ok(torn) == "series file has no valid Parquet footer"
    pq.read_metadata(good)        # the oracle agrees: pyarrow reads the good one ...
    with pytest.raises(Exception, match="(?i)parquet"):
        pq.read_metadata(torn)    # ... and not the torn one


def test_not_a_batch_directory_creates_nothing(tmp_path):
    with pytest.raises(ConfigurationError, match="not a batch directory"):
        RunStore(tmp_path / "none", create=False)
    assert not (tmp_path / "none").exists()


def test_clean_temp_removes_leftovers_only(tmp_path):
    store = RunStore(tmp_path)
    store.commit(_record("ab1"))
    shard = store.runs_dir / "ab"
    shard.mkdir()
    for d in (store.root, store.runs_dir, shard):
        (d / "x.parquet.tmp-0123abcd").write_bytes(b"PAR1 torn")
    assert store.clean_temp() == 3
    assert store.clean_temp() == 0
    assert set(store.records()) == {"ab1"}


def test_summary_table_columns_and_params(tmp_path, monkeypatch):
    import orchestrator.store as store_module

    monkeypatch.setattr(store_module, "SUMMARY_CHUNK", 2)     # several row groups
    store = RunStore(tmp_path)
    store.commit(_record("b"))
    store.commit(_record("a", status="diverged", params={"plant.D": 2, "grid": [1, 2]}))
    store.commit(_record("c", params={"plant.D": 0.5}))
    assert store.write_summary() == 3
    table = store.read_summary()
    assert list(table.columns[:len(SUMMARY_COLUMNS)]) == list(SUMMARY_COLUMNS)
    assert list(table["run_id"]) == ["a", "b", "c"]
    assert table["plant.D"].tolist() == [2.0, 1.0, 0.5]
    assert table["grid"][0] == "[1, 2]" and pd.isna(table["grid"][1])
    assert pq.ParquetFile(store.summary_path).num_row_groups == 2
    on_disk = pd.read_parquet(store.summary_path)
    assert on_disk["status"].tolist() == ["diverged", "ok", "ok"]
    assert str(on_disk["seed"].dtype) == "Int64" and str(on_disk["stable"].dtype) == "boolean"
    assert pq.read_schema(store.summary_path).field("J").type == "double"
    expected = summary_frame([store.read_record(r) for r in ("a", "b", "c")])
    pd.testing.assert_frame_equal(on_disk[expected.columns], expected)


def test_summary_of_no_records_has_the_columns():
    assert list(summary_frame([]).columns) == [*SUMMARY_COLUMNS, "engine"]


def test_lock_is_exclusive_across_processes(tmp_path):
    store = RunStore(tmp_path)
    code = ("import sys; from orchestrator.store import RunStore\n"
            "try:\n    RunStore(sys.argv[1]).lock().__enter__()\n"
            "except ValueError as e:\n    print(e); sys.exit(3)\n")
    with store.lock():
        busy = subprocess.run([sys.executable, "-c", code, str(tmp_path)],
                              capture_output=True, text=True, env=_env())
    assert busy.returncode == 3 and "in use by another batch" in busy.stdout
    free = subprocess.run([sys.executable, "-c", code, str(tmp_path)], env=_env())
    assert free.returncode == 0


def _env():
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}
