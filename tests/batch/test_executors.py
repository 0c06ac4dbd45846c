"""Executors, resume and failure handling, on a fast fake runner (no FMU)."""

import json
import signal

import pandas as pd
import pytest
from fake_runner import DiesOnArrival, FakeRunner

from orchestrator.batch import RunSpec, montecarlo_specs, run_batch
from orchestrator.store import RunStore
from swdelay.errors import ConfigurationError

FAULTS = {
    "die_once": {"fake.die": "once"},
    "die_always": {"fake.die": "always"},
    "config": {"fake.fail": "config"},
    "fmu": {"fake.fail": "fmu"},
    "hang": {"fake.sleep": 30.0},
    "diverge": {"fake.diverge": True},
}
EXPECTED = {"die_once": ("ok", 2), "die_always": ("worker_died", 3),
            "config": ("config_invalid", 1), "fmu": ("fmu_error", 1),
            "hang": ("timeout", 1),
            "diverge": ("diverged", 1)}


def _specs(n=4):
    return montecarlo_specs("fake", n, controllers=("U1", "U2"), seed=3)


def _records(out):
    return {r["run_id"]: r for r in RunStore(out).records().values()}


def _by_fault(out, runner):
    recs = _records(out)
    return {name: recs[runner.prepare(RunSpec("fake", over)).run_id]
            for name, over in FAULTS.items()}


def test_serial_and_processes_agree_and_resume_runs_nothing(tmp_path):
    runner = FakeRunner(tmp_path)
    serial = run_batch(_specs(), out_dir=tmp_path / "s", runner=runner)
    procs = run_batch(_specs(), executor="processes", workers=2, out_dir=tmp_path / "p",
                      runner=runner)
    assert serial.executed == procs.executed == 8
    j_s = {k: r["J"] for k, r in _records(tmp_path / "s").items()}
    j_p = {k: r["J"] for k, r in _records(tmp_path / "p").items()}
    assert j_s == j_p and len(j_s) == 8
    again = run_batch(_specs(), executor="processes", workers=2, out_dir=tmp_path / "p",
                      runner=runner)
    assert (again.executed, again.skipped, again.throughput) == (0, 8, 0.0)


def test_changing_one_parameter_reruns_exactly_one_task(tmp_path):
    runner = FakeRunner(tmp_path)
    specs = _specs(3)
    run_batch(specs, out_dir=tmp_path, runner=runner)
    specs[4] = specs[4].with_overrides(**{"fake.gain": 0.5})
    report = run_batch(specs, out_dir=tmp_path, runner=runner)
    assert (report.executed, report.skipped) == (1, 5)
    assert len(_records(tmp_path)) == 7          # the old record stays, keyed by its id
    table = pd.read_parquet(tmp_path / "runs.parquet")
    assert table["run_id"].is_unique and len(table) == 7


def test_leftover_temp_files_are_ignored_and_cleaned(tmp_path):
    runner = FakeRunner(tmp_path)
    specs = _specs(2)
    run_batch(specs[:2], out_dir=tmp_path, runner=runner)
    store = RunStore(tmp_path)
    victim = runner.prepare(specs[2]).run_id
    store.series_path(victim).parent.mkdir(exist_ok=True)
    store.series_path(victim).with_name(f"{victim}.parquet.tmp-dead").write_bytes(b"PAR1 torn")
    (store.root / "batch.json.tmp-dead").write_text('{"format": ')
    report = run_batch(specs, out_dir=tmp_path, runner=runner)
    assert (report.executed, report.skipped) == (2, 2)
    assert not [p for p in tmp_path.rglob("*") if ".tmp-" in p.name]
    assert _records(tmp_path)[victim]["status"] == "ok"


def test_injected_failures_processes(tmp_path):
    runner = FakeRunner(tmp_path)
    specs = _specs(3) + [RunSpec("fake", over) for over in FAULTS.values()]
    report = run_batch(specs, executor="processes", workers=2, out_dir=tmp_path,
                       runner=runner, timeout=3.0, retries=2, store="full")
    assert report.total == report.executed == 12
    found = _by_fault(tmp_path, runner)
    assert {k: (r["status"], r["attempts"]) for k, r in found.items()} == EXPECTED
    assert "killed after 3.0 s" in found["hang"]["error"]
    assert "exit code 3" in found["die_always"]["error"]
    assert "fake invalid value" in found["config"]["error"]
    assert report.statuses["ok"] == 6 + 1, (report.statuses, _records(tmp_path))
    recs = _records(tmp_path)
    assert len(recs) == 12
    ts = [r for r in recs.values() if r["series"]]
    assert {r["status"] for r in ts} == {"ok", "diverged"}   # partial rows kept on failure


def test_an_invalid_spec_stops_the_batch_before_anything_is_created(tmp_path):
    runner = FakeRunner(tmp_path)
    specs = _specs(2) + [RunSpec("fake", {"fake.invalid": True})]
    with pytest.raises(ConfigurationError, match=r"^1 of 5 runs are invalid, nothing was run: "
                       r"fake.invalid: rejected \(1 run, e.g. fake fake.invalid=True\)$"):
        run_batch(specs, executor="processes", workers=2, out_dir=tmp_path / "out",
                  runner=runner)
    assert not (tmp_path / "out").exists()


def test_retries_zero_records_the_first_death(tmp_path):
    runner = FakeRunner(tmp_path)
    run_batch([RunSpec("fake", FAULTS["die_once"])], executor="processes", workers=1,
              out_dir=tmp_path, runner=runner, retries=0)
    (rec,) = _records(tmp_path).values()
    assert (rec["status"], rec["attempts"]) == ("worker_died", 1)
    report = run_batch([RunSpec("fake", FAULTS["die_once"])], executor="processes",
                       workers=1, out_dir=tmp_path, runner=runner, rerun=("worker_died",))
    assert report.executed == 1 and report.statuses == {"ok": 1}


def test_workers_that_die_while_starting_stop_the_batch_with_a_reason(tmp_path):
    """A broken set-up (e.g. no __main__ guard) must not respawn workers for ever."""
    with pytest.raises(RuntimeError, match=r"die while starting \(6 times, last exit code 4\)"):
        run_batch(_specs(2), executor="processes", workers=1, out_dir=tmp_path,
                  runner=DiesOnArrival(tmp_path))


def test_serial_watchdog_times_out_python_code(tmp_path):
    report = run_batch([RunSpec("fake", {"fake.spin": 5.0})], out_dir=tmp_path,
                       runner=FakeRunner(tmp_path), timeout=0.5)
    assert report.statuses == {"timeout": 1}
    (rec,) = _records(tmp_path).values()
    assert "0.5 s" in rec["error"], rec["error"]      # the watchdog's limit, not the 5 s spin


@pytest.mark.parametrize("kwargs, match", [
    ({"executor": "threads"}, "executor: 'threads'"),
    ({"scheduler": "tcp://x:1"}, "only valid with executor='dask'"),
    ({"retries": -1}, "retries: -1"),
    ({"workers": 0}, "--workers: 0 is not an integer >= 1"),
    ({"timeout": 0.0}, "--timeout: 0.0 is not a finite number of seconds > 0"),
    ({"timeout": float("inf")}, "--timeout: inf is not a finite number of seconds > 0"),
    ({"store": "all"}, "--store: 'all' is not one of summary, decimated, full"),
    ({"rerun": ("oops",)}, "unknown status.*oops"),
])
def test_bad_arguments(tmp_path, kwargs, match):
    with pytest.raises(ConfigurationError, match=match):
        run_batch([], out_dir=tmp_path, runner=FakeRunner(), **kwargs)


@pytest.mark.slow
def test_dask_local_cluster_failures_and_identity(tmp_path):
    runner = FakeRunner(tmp_path)
    specs = _specs(3) + [RunSpec("fake", FAULTS[k]) for k in ("die_once", "die_always",
                                                              "config", "diverge")]
    report = run_batch(specs, executor="dask", workers=2, out_dir=tmp_path / "d",
                       runner=runner, retries=2)
    assert report.executed == 10
    recs = _records(tmp_path / "d")
    found = {k: recs[runner.prepare(RunSpec("fake", FAULTS[k])).run_id]
             for k in ("die_once", "die_always", "config", "diverge")}
    # a death inside a chunk of several runs is charged to none of them (they are rerun
    # one by one); a run that dies alone is charged one attempt per death
    assert found["die_once"]["status"] == "ok"
    assert (found["die_always"]["status"], found["die_always"]["attempts"]) == \
        ("worker_died", 3)
    assert found["config"]["status"] == "config_invalid"
    assert found["diverge"]["status"] == "diverged"
    bystanders = [r for r in recs.values() if not any(k.startswith("fake.")
                                                      for k in r["params"])]
    assert len(bystanders) == 6
    assert {(r["status"], r["attempts"]) for r in bystanders} == {("ok", 1)}
    serial = run_batch(_specs(3), out_dir=tmp_path / "s", runner=runner)
    assert serial.executed == 6
    for rid, rec in _records(tmp_path / "s").items():
        assert json.dumps(rec["J"]) == json.dumps(recs[rid]["J"])


@pytest.mark.slow
def test_dask_submission_is_bounded_and_chunked(tmp_path):
    """Issue 10, seen 8: every Dask task was submitted at once. A real (in-process)
    LocalCluster; the client's submit is wrapped only to count the futures outstanding."""
    from distributed import Client, LocalCluster

    from orchestrator.batch.executors import IN_FLIGHT_PER_THREAD, MAX_CHUNK, DaskRunner

    runner = FakeRunner(tmp_path)
    tasks = [runner.prepare(s) for s in montecarlo_specs("fake", 600, controllers=("U1",),
                                                          seed=4)]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        submitted, outstanding = [], []
        real_submit = client.submit

        def counting_submit(*args, **kwargs):
            outstanding.append(sum(not f.done() for f in submitted))
            fut = real_submit(*args, **kwargs)
            submitted.append(fut)
            return fut

        client.submit = counting_submit
        batches = list(DaskRunner(client, runner).run(tasks))
    outcomes = [o for batch in batches for o in batch]
    assert sorted(o.record["run_id"] for o in outcomes) == sorted(t.run_id for t in tasks)
    assert {o.record["status"] for o in outcomes} == {"ok"}
    assert max(outstanding) < IN_FLIGHT_PER_THREAD * 2          # 2 worker threads
    assert len(submitted) < len(tasks) / 4                      # short runs travel chunked
    assert max(len(b) for b in batches) <= IN_FLIGHT_PER_THREAD * 2 * MAX_CHUNK


def test_a_worker_imports_the_pole_placement_before_its_first_run_starts():
    """scipy.signal (pole placement of a scenario's gains, 1.3-1.7 s to import here) is a
    worker's one-off cost, paid by ``warm_up`` before the first run's timeout starts; when
    the first run paid it, a ``--timeout 1`` Monte Carlo of the paper timed out every run.
    Checked in a fresh interpreter, as a spawned worker starts."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from orchestrator.batch.tasks import warm_up\n"
            "before = 'scipy.signal' in sys.modules\n"
            "warm_up()\n"
            "print(before, 'scipy.signal' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "True"]


@pytest.mark.slow
def test_local_dask_workers_leave_ctrl_c_to_the_driver():
    """A terminal's Ctrl-C reaches the whole process group; our LocalCluster's workers
    ignore it (a second one during the driver's cleanup printed a traceback per worker),
    as the processes executor's workers do. The driver still handles it (test_kill)."""
    from orchestrator.batch.executors import dask_client

    with dask_client(workers=2) as client:
        seen = client.run(lambda: signal.getsignal(signal.SIGINT) == signal.SIG_IGN)
    assert list(seen.values()) == [True, True]
