"""A stored result is the result of exactly what its run id describes, and a directory
holds one batch: edits mid-batch, damaged files, code changes, mixing, reruns."""

import os
import subprocess
import sys
import time

import pytest
from dask_cluster import ROOT, worker_env
from fake_runner import FakeRunner

from orchestrator.batch import RunSpec, Task, execute, montecarlo_specs, run_batch
from orchestrator.batch.identity import _tree_digest, code_identity
from orchestrator.store import RunStore
from swdelay.errors import ConfigurationError

SCENARIO = (ROOT / "orchestrator" / "scenarios" / "paper.toml").read_text().replace(
    '"../data/paper_switching_signal.csv"',
    repr(str(ROOT / "orchestrator" / "data" / "paper_switching_signal.csv")).replace("'", '"'))


def _specs(n=3):
    return montecarlo_specs("fake", n, controllers=("U1", "U2"), seed=3)


def _j(out):
    return {rid: r["J"].hex() for rid, r in RunStore(out).records().items()}


@pytest.mark.slow
@pytest.mark.parametrize("action", ["edit", "delete"])
def test_editing_the_scenario_mid_batch_changes_no_stored_result(tmp_path, action):
    """Issue 10, seen 1: the edited file's results were stored under the original ids, and
    a worker that found no file recorded a permanent config_invalid."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "my.toml").write_text(SCENARIO)
    cmd = [sys.executable, "-m", "orchestrator", "montecarlo", "my.toml", "-n", "4",
           "--controllers", "U1,U2", "--seed", "2", "--set", "simulation.T=1.5",
           "--executor", "processes", "--workers", "2", "--no-progress", "--out", "mc"]
    proc = subprocess.Popen(cmd, cwd=work, env=worker_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    db = work / "mc" / "records.sqlite"
    deadline = time.monotonic() + 120
    while not db.is_file() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    if action == "edit":
        (work / "my.toml").write_text(SCENARIO.replace("D = 1.0", "D = 0.5"))
    else:
        (work / "my.toml").unlink()
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "ok 8" in stdout

    pristine = tmp_path / "pristine"
    pristine.mkdir()
    (pristine / "my.toml").write_text(SCENARIO)
    ref = subprocess.run([*cmd[:-1], str(tmp_path / "ref")], cwd=pristine, env=worker_env(),
                         capture_output=True, text=True, timeout=300)
    assert ref.returncode == 0, ref.stderr
    assert _j(work / "mc") == _j(tmp_path / "ref") and len(_j(tmp_path / "ref")) == 8

    # the edited file is other content: other ids, and refused in the same directory; a
    # deleted one is named
    again = subprocess.run(cmd, cwd=work, env=worker_env(), capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 2
    if action == "edit":
        assert "holds a different batch" in again.stderr and "--append" in again.stderr
    else:
        assert "my.toml" in again.stderr and len(again.stderr.strip().splitlines()) == 1


def _full_batch(tmp_path):
    runner = FakeRunner(tmp_path)
    out = tmp_path / "b"
    first = run_batch(_specs(), out_dir=out, runner=runner, store="full")
    assert first.executed == 6
    return runner, out, RunStore(out)


def test_truncated_and_empty_series_are_redone_and_summarize_names_them(tmp_path):
    from orchestrator.analysis import summarize

    runner, out, store = _full_batch(tmp_path)
    rows = sorted(store.records().values(), key=lambda r: r["run_id"])
    half, empty = rows[0], rows[1]
    path = out / half["series"]
    path.write_bytes(path.read_bytes()[: half["series_size"] // 2])
    (out / empty["series"]).write_bytes(b"")
    summary = summarize(out)
    assert set(summary.unreadable) == {half["run_id"], empty["run_id"]}
    assert len(summary.runs) == 4
    text = (out / "summary.md").read_text()
    assert "## Unreadable records (2" in text
    assert f"`{half['run_id']}`: series file has" in text
    assert f"`{empty['run_id']}`: series file has 0 bytes" in text

    again = run_batch(_specs(), out_dir=out, runner=runner, store="full")
    assert (again.executed, again.skipped) == (2, 4)
    assert set(again.damaged) == {half["run_id"], empty["run_id"]}
    assert "2 damaged redone" in again.line()
    assert store.completion() == ({r["run_id"]: "ok" for r in rows}, {})
    assert (out / half["series"]).stat().st_size == half["series_size"]


def test_verify_catches_a_corrupted_series_that_keeps_its_size(tmp_path):
    runner, out, store = _full_batch(tmp_path)
    victim = next(iter(store.records().values()))
    path = out / victim["series"]
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0xFF
    path.write_bytes(bytes(data))
    assert run_batch(_specs(), out_dir=out, runner=runner, store="full").executed == 0
    checked = run_batch(_specs(), out_dir=out, runner=runner, store="full", verify=True)
    assert checked.executed == 1 and list(checked.damaged) == [victim["run_id"]]


def test_rerun_failed_covers_every_status_or_the_chosen_ones(tmp_path):
    runner = FakeRunner(tmp_path)
    specs = [RunSpec("fake", {"fake.fail": "config"}), RunSpec("fake", {"fake.fail": "fmu"}),
             RunSpec("fake", {"fake.diverge": True}), RunSpec("fake", {"fake.gain": 0.5})]
    run_batch(specs, out_dir=tmp_path / "b", runner=runner)
    only = run_batch(specs, out_dir=tmp_path / "b", runner=runner, rerun=("fmu_error",))
    assert only.executed == 1
    every = run_batch(specs, out_dir=tmp_path / "b", runner=runner,
                      rerun=("config_invalid", "fmu_error", "diverged", "timeout",
                             "worker_died", "mismatch"))
    assert (every.executed, every.skipped) == (3, 1)


def test_a_worker_with_other_code_records_mismatch_and_computes_nothing(tmp_path):
    task = FakeRunner(tmp_path).prepare(RunSpec("fake", {"fake.gain": 0.5}))
    other = Task(task.run_id, task.spec, task.scenario_sha256, task.content, task.fmu,
                 {"version": "9.9", "sha256": "0" * 64}, task.info)
    out = execute(other, FakeRunner(tmp_path))
    assert out.record["status"] == "mismatch" and out.data is None
    assert "the batch needs 9.9 000000000000" in out.record["error"]
    forged = Task("0" * 64, task.spec, task.scenario_sha256, task.content, task.fmu,
                  task.code, task.info)
    assert "does not match its payload" in execute(forged, FakeRunner()).record["error"]
    tampered = Task(task.run_id, task.spec, task.scenario_sha256, {"fake": "edited"},
                    task.fmu, task.code, task.info)
    assert "content does not match" in execute(tampered, FakeRunner()).record["error"]


def test_the_code_digest_follows_every_source_file(tmp_path):
    tree = tmp_path / "pkg"
    (tree / "sub").mkdir(parents=True)
    (tree / "a.py").write_text("x = 1\n")
    (tree / "sub" / "m.c").write_text("int f(void) { return 1; }\n")
    (tree / "notes.txt").write_text("not code")
    before = _tree_digest(tree).hexdigest()
    (tree / "notes.txt").write_text("still not code")
    assert _tree_digest(tree).hexdigest() == before
    (tree / "sub" / "m.c").write_text("int f(void) { return 2; }\n")
    assert _tree_digest(tree).hexdigest() != before
    ident = code_identity()
    import swdelay

    assert ident["version"] == swdelay.__version__ and len(ident["sha256"]) == 64


def test_a_directory_holds_one_batch_unless_appended(tmp_path):
    runner = FakeRunner(tmp_path)
    out = tmp_path / "b"
    mc1 = {"command": "montecarlo", "scenario": "s", "seed": 1}
    mc2 = {"command": "montecarlo", "scenario": "s", "seed": 2}
    specs1 = montecarlo_specs("fake", 2, controllers=("U1",), seed=1)
    specs2 = montecarlo_specs("fake", 2, controllers=("U1",), seed=2)
    run_batch(specs1, out_dir=out, runner=runner, batch=mc1)
    with pytest.raises(ConfigurationError, match=r"holds a different batch \(montecarlo, "
                       r"scenario s, seed 1, .*this one is montecarlo, scenario s, seed 2"):
        run_batch(specs2, out_dir=out, runner=runner, batch=mc2)
    assert len(RunStore(out).records()) == 2
    sweep = {"command": "sweep", "scenario": "s", "grid": {"fake.gain": [0.5]}}
    with pytest.raises(ConfigurationError, match="holds a different batch"):
        run_batch([RunSpec("fake", {"fake.gain": 0.5})], out_dir=out, runner=runner,
                  batch=sweep)
    run_batch(specs2, out_dir=out, runner=runner, batch=mc2, append=True)
    assert run_batch(specs2, out_dir=out, runner=runner, batch=mc2).executed == 0
    assert len(RunStore(out).manifest()["batches"]) == 2
    from orchestrator.analysis import summarize

    assert "4 runs (ok 4); 4 random switching signals (seed 1, 2)." in summarize(out).markdown


@pytest.mark.parametrize("argv, match", [
    (["montecarlo", "paper", "-n", "2", "--controllers", "U1,U9"],
     r"--controllers: unknown controller\(s\) 'U9'"),
    (["sweep", "paper", "--grid", "plant.D=0.99,-1"], r"--grid plant.D=-1.0: plant.D"),
    (["sweep", "paper", "--grid", "plant.D=abc"], r"--grid plant.D: expected a number"),
    (["sweep", "paper", "--grid", "controller.type=U1,U9"], r"--grid controller.type: unk"),
    (["montecarlo", "paper", "-n", "2", "--workers", "0"], r"--workers: 0 is not an integer"),
    (["montecarlo", "paper", "-n", "0"], r"n: 0 is not an integer >= 1"),
    (["montecarlo", "paper", "-n", "1", "--set", "signal.file=x.csv"],
     r"signal.file: cannot be overridden in a batch"),
    (["montecarlo", "paper", "-n", "1", "--rerun-failed", "ok2"], r"unknown status.*ok2"),
])
def test_invalid_specs_are_rejected_up_front_with_one_line_and_rc_2(tmp_path, argv, match):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "orchestrator", *argv, "--out", str(out),
                           "--executor", "serial", "--no-progress"], cwd=ROOT,
                          env=worker_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    import re

    assert re.search(match, proc.stderr), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not out.exists()
    assert os.listdir(tmp_path) == []


def test_storage_levels_keep_what_they_say(tmp_path):
    import pandas as pd

    from orchestrator.batch.tasks import DECIMATED_ROWS

    runner = FakeRunner(tmp_path, steps=5000)
    spec = [RunSpec("fake", {"fake.gain": 0.5})]
    sizes = {}
    for level in ("summary", "decimated", "full"):
        out = tmp_path / level
        run_batch(spec, out_dir=out, runner=runner, store=level)
        (rec,) = RunStore(out).records().values()
        sizes[level] = rec["series_size"]
        if level == "summary":
            assert rec["series"] is None and rec["J"] > 0 and rec["J_trapezoid"] > 0
            continue
        df = pd.read_parquet(out / rec["series"])
        full_rows = 5001
        if level == "full":
            assert len(df) == full_rows
        else:
            assert len(df) <= DECIMATED_ROWS + 1 and df["time"].iloc[-1] == 500.0
            assert df["time"].iloc[0] == 0.0
    assert sizes["decimated"] < sizes["full"]
    # issue 10, seen 8: one result shipped to the driver was 664 kB (the full series)
    import pickle

    from orchestrator.batch import execute

    task = runner.prepare(spec[0])
    shipped = {level: len(pickle.dumps(execute(task.with_store(level), runner)))
               for level in ("summary", "full")}
    assert shipped["summary"] < 4096 < shipped["full"]
