"""The durable store: atomic writes, completion records, summary table, lock."""

import json
import os
import subprocess
import sys

import pandas as pd
import pyarrow.parquet as pq
import pytest

from orchestrator.store import SUMMARY_COLUMNS, RunStore, atomic_write, summary_frame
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
    assert stored["J"] is None          # NaN is stored as null, JSON stays strict
    assert store.read_record("r1")["status"] == "ok"
    assert json.loads(store.record_path("r1").read_text())["timeseries"] is None
    with pytest.raises(ConfigurationError, match="status: 'weird'"):
        store.commit(_record("r2", status="weird"))


def test_incomplete_or_corrupt_records_are_not_complete(tmp_path):
    store = RunStore(tmp_path)
    store.record_path("bad").write_text('{"run_id": "bad", "sta')       # torn (not atomic)
    store.record_path("other").write_text(json.dumps(_record("else")))  # wrong id
    store.record_path("nots").write_text(json.dumps(_record("nots", timeseries="runs/x.parquet")))
    store.commit(_record("good"))
    assert set(store.records()) == {"good"}


def test_clean_temp_removes_leftovers_only(tmp_path):
    store = RunStore(tmp_path)
    store.commit(_record("r1"))
    for d in (store.root, store.runs_dir, store.records_dir):
        (d / "x.parquet.tmp-0123abcd").write_bytes(b"PAR1 torn")
    assert store.clean_temp() == 3
    assert store.clean_temp() == 0
    assert set(store.records()) == {"r1"}


def test_summary_table_columns_and_params(tmp_path):
    store = RunStore(tmp_path)
    store.commit(_record("b"))
    store.commit(_record("a", status="diverged", params={"plant.D": 2, "grid": [1, 2]}))
    table = store.write_summary()
    assert list(table.columns[:len(SUMMARY_COLUMNS)]) == list(SUMMARY_COLUMNS)
    assert list(table["run_id"]) == ["a", "b"]
    assert table["plant.D"].tolist() == [2.0, 1.0]
    assert table["grid"][0] == "[1, 2]" and pd.isna(table["grid"][1])
    on_disk = pd.read_parquet(store.summary_path)
    assert on_disk["status"].tolist() == ["diverged", "ok"]
    assert pq.read_schema(store.summary_path).field("J").type == "double"


def test_summary_of_no_records_has_the_columns():
    assert list(summary_frame([]).columns) == list(SUMMARY_COLUMNS)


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
