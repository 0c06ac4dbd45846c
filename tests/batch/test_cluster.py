"""Real external Dask clusters: workers in other directories with their own HOME and FMU
cache, and the schedulers a batch cannot use (unreachable, malformed, without workers)."""

import socket
import subprocess
import sys

import pytest
from dask_cluster import ROOT, scheduler, worker_env

from orchestrator.batch import montecarlo_specs, run_batch
from orchestrator.store import RunStore
from swdelay.errors import ConfigurationError

SCENARIO = (ROOT / "orchestrator" / "scenarios" / "paper.toml").read_text().replace(
    '"../data/paper_switching_signal.csv"',
    repr(str(ROOT / "orchestrator" / "data" / "paper_switching_signal.csv")).replace("'", '"'))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _j(out):
    return {rid: r["J"].hex() for rid, r in RunStore(out).records().items()}


@pytest.mark.slow
def test_blind_workers_in_other_directories_give_bitwise_identical_j(tmp_path, monkeypatch):
    """Relative scenario path, workers elsewhere with another my.toml and their own cache."""
    driver = tmp_path / "driver"
    driver.mkdir()
    (driver / "my.toml").write_text(SCENARIO)
    monkeypatch.chdir(driver)
    specs = montecarlo_specs("my.toml", 2, controllers=("U1", "exact"), seed=5,
                             overrides={"simulation.T": 0.5})
    reference = run_batch(specs, executor="processes", workers=2, out_dir=tmp_path / "ref")
    assert reference.statuses == {"ok": 4}

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "my.toml").write_text(SCENARIO.replace("D = 1.0", "D = 0.5"))  # a trap
    caches = []
    with scheduler(tmp_path) as (address, start_worker):
        for i in range(2):
            home, cache = elsewhere / f"home{i}", elsewhere / f"cache{i}"
            home.mkdir()
            caches.append(cache)
            start_worker(elsewhere, worker_env(home, cache))
        report = run_batch(specs, executor="dask", scheduler=address,
                           out_dir=tmp_path / "dask", connect_timeout=30)
    assert report.statuses == {"ok": 4}
    assert _j(tmp_path / "dask") == _j(tmp_path / "ref")
    built = [list((c / "fmus").glob("*.fmu")) for c in caches]
    assert any(built), "no worker built its own FMU"
    pids = {r["pid"] for r in RunStore(tmp_path / "dask").records().values()}
    ref_pids = {r["pid"] for r in RunStore(tmp_path / "ref").records().values()}
    assert not pids & ref_pids


@pytest.mark.slow
def test_a_scheduler_without_workers_fails_within_the_connect_timeout(tmp_path):
    with scheduler(tmp_path) as (address, _):
        with pytest.raises(ConfigurationError, match=r"no worker joined within 2 s"):
            run_batch(montecarlo_specs("paper", 1, controllers=("U1",)), executor="dask",
                      scheduler=address, out_dir=tmp_path / "out", connect_timeout=2)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address, match", [
    ("tcp://127.0.0.1:{port}", r"cannot connect within 2 s \(Connection refused\)"),
    ("not a url::", "malformed address"),
    ("tcp://127.0.0.1", "malformed address .*missing port"),
    ("foo://x:1", "malformed address .*unknown address scheme"),
])
def test_unusable_scheduler_addresses_fail_fast_and_create_nothing(tmp_path, address, match):
    address = address.format(port=_free_port())
    with pytest.raises(ConfigurationError, match=match):
        run_batch(montecarlo_specs("paper", 1, controllers=("U1",)), executor="dask",
                  scheduler=address, out_dir=tmp_path / "out", connect_timeout=2)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address, expected", [
    ("tcp://127.0.0.1:{port}", "cannot connect within 2 s"),
    ("not a url::", "malformed address"),
])
def test_cli_unusable_scheduler_is_one_line_rc_2(tmp_path, address, expected):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator", "montecarlo", "paper", "-n", "1",
         "--executor", "dask", "--scheduler", address.format(port=_free_port()),
         "--connect-timeout", "2", "--no-progress", "--out", str(out)],
        cwd=ROOT, env=worker_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], proc.stderr
    assert not out.exists()
