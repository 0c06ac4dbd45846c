"""kill -9 of a running batch (driver and workers), then the same command again."""

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from orchestrator.batch import montecarlo_specs, run_batch
from orchestrator.store import RunStore

ROOT = Path(__file__).resolve().parents[2]
N, T, SEED = 8, 3.0, 9


def _command(out, executor="processes"):
    return [sys.executable, "-m", "orchestrator", "montecarlo", "paper", "-n", str(N),
            "--controllers", "U1,U2", "--seed", str(SEED), "--set", f"simulation.T={T}",
            "--executor", executor, "--workers", "2", "--no-progress", "--out", str(out)]


def _env():
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _recorded(out: Path) -> int:
    """Rows committed to the batch's database (read-only, while the driver writes)."""
    db = out / "records.sqlite"
    if not db.is_file():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as con:
            return con.execute("SELECT count(*) FROM runs").fetchone()[0]
    except sqlite3.OperationalError:      # table not created yet
        return 0


def _wait_for_records(proc, out: Path, at_least: int, limit_s: float = 120.0) -> None:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline and proc.poll() is None:
        if _recorded(out) >= at_least:
            return
        time.sleep(0.02)


def _kill_when_some_done(out: Path, at_least: int, limit_s: float = 120.0) -> int:
    proc = subprocess.Popen(_command(out), env=_env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for_records(proc, out, at_least, limit_s)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    for _ in range(100):
        if not _group_alive(proc.pid):
            break
        time.sleep(0.05)
    assert not _group_alive(proc.pid), "workers survived the kill"
    return _recorded(out)


@pytest.mark.slow
@pytest.mark.chaos
def test_kill_9_then_rerun_gives_one_ok_record_per_run_and_the_same_j(tmp_path):
    out = tmp_path / "killed"
    done_at_kill = _kill_when_some_done(out, at_least=3)
    total = 2 * N
    assert 3 <= done_at_kill < total, "the batch finished before the kill; enlarge it"
    rerun = subprocess.run(_command(out), env=_env(), capture_output=True, text=True,
                           timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{done_at_kill} already complete" in rerun.stdout
    assert "runs/s" in rerun.stdout
    records = RunStore(out).records()
    assert len(records) == total and {r["status"] for r in records.values()} == {"ok"}
    assert not [p for p in out.rglob("*") if ".tmp-" in p.name]
    table = pd.read_parquet(out / "runs.parquet")
    assert table["run_id"].is_unique and len(table) == total

    reference = tmp_path / "reference"
    specs = montecarlo_specs("paper", N, controllers=("U1", "U2"), seed=SEED,
                             overrides={"simulation.T": T})
    run_batch(specs, executor="processes", workers=2, out_dir=reference)
    expected = {rid: r["J"].hex() for rid, r in RunStore(reference).records().items()}
    assert {rid: r["J"].hex() for rid, r in records.items()} == expected


@pytest.mark.slow
@pytest.mark.chaos
@pytest.mark.parametrize("executor", ["processes", "dask"])
def test_ctrl_c_ends_with_one_line_rc_130_and_a_resumable_directory(tmp_path, executor):
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(_command(out, executor), env=_env(), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_records(proc, out, at_least=2)
        proc.send_signal(signal.SIGINT)          # the driver only, as a terminal would
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "interrupted" in lines[0], stderr
    assert "Traceback" not in stderr and "the same command resumes" in lines[0]
    done = _recorded(out)
    assert 2 <= done < 2 * N
    assert f"{done} runs recorded" in lines[0]
    for _ in range(100):
        if not _group_alive(proc.pid):
            break
        time.sleep(0.05)
    assert not _group_alive(proc.pid), "workers outlived the interrupted driver"
    rerun = subprocess.run(_command(out), env=_env(), capture_output=True, text=True,
                           timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{done} already complete" in rerun.stdout and "ok 16" in rerun.stdout
