"""The reproduction's runs on orchestrator.batch: run ids, the resume cache, the executors,
the progress bars of fixed length and the oracle runs.

Runs here are short (T <= 1 s of the paper scenario) and in-process (``serial``) unless
the test is about the worker processes.
"""

import json
import logging
import math

import numpy as np
import pandas as pd
import pytest
from support.fakes import RecordingBar

from orchestrator.batch import RunSpec
from orchestrator.batch.executors import open_executor
from orchestrator.reproduce import execution
from orchestrator.reproduce.execution import RunCache, Runner, RunOutcome
from orchestrator.reproduce.plan import PAPER_T, PaperRun, extended_signal, published_specs
from orchestrator.reproduce.runner import (
    EXTENDED,
    PAPER,
    PUBLISHED,
    PUBLISHED_ENGINE,
    PaperRunner,
    run_spec,
)
from orchestrator.scenario import Scenario
from orchestrator.signals import SwitchingSignal
from swdelay.errors import ConfigurationError, FMUError

SHORT = 0.5
LONGER = 1.5


@pytest.fixture(scope="module")
def runner():
    return PaperRunner(extended_signal(SwitchingSignal.paper(), 20.0, seed=1))


def _serial(runner, cache=None, **kw):
    return Runner(runner, 1.0, executor="serial", cache=cache, **kw)


# ----------------------------------------------------------------------------- run specs


def test_a_paper_run_is_a_batch_spec_with_its_overrides_and_horizon():
    spec = run_spec(PaperRun("U2", False, "compat", 5e-4, T=3.0, delay_steps=1900,
                             history="published"), D_c=1.0)
    o = spec.override_dict
    assert spec.scenario == PAPER
    assert o == {"controller.type": "U2", "controller.use_dwell_time": False,
                 "controller.discretization": "compat", "controller.history": "published",
                 "controller.delay": 1.0, "simulation.h": 5e-4,
                 "simulation.integrator": "euler", "plant.D": 0.95, "simulation.T": 3.0}
    assert run_spec(PaperRun("U1", extended=True), 1.0).scenario == EXTENDED
    assert run_spec(PaperRun("U1", published=True), 1.0).scenario == PUBLISHED
    assert run_spec(PaperRun("U1", keep=True), 1.0) == run_spec(PaperRun("U1"), 1.0)


def test_run_ids_name_exactly_what_is_run(runner):
    ids = {name: runner.prepare(run_spec(spec, 1.0)).run_id for name, spec in {
        "base": PaperRun("U1"), "kept": PaperRun("U1", keep=True),
        "h": PaperRun("U1", h=5e-4), "T": PaperRun("U1", T=5.0),
        "extended": PaperRun("U1", extended=True), "oracle": PaperRun("U1", published=True),
        "dwell": PaperRun("U1", False)}.items()}
    assert ids["base"] == ids["kept"]                       # keep is not part of the run
    assert len(set(ids.values())) == len(ids) - 1


def test_the_extended_content_carries_the_signal_and_workers_read_no_file(runner):
    task = runner.prepare(run_spec(PaperRun("U1", extended=True), 1.0))
    assert "file" not in task.content["signal"]
    sig = Scenario.from_dict(task.content).signal()
    paper = SwitchingSignal.paper()
    assert len(sig.instants) > len(paper.instants)
    np.testing.assert_array_equal(sig.instants[:len(paper.instants)], paper.instants)
    assert task.content["signal"]["tau_d"] == 0.9


def test_an_unknown_scenario_source_is_refused(runner):
    with pytest.raises(ConfigurationError, match="'mine' is not one of the reproduction's"):
        runner.prepare(RunSpec("mine"))


def test_an_invalid_override_is_refused_before_anything_runs(runner):
    with pytest.raises(ConfigurationError, match="not on the grid h = 0.002"):
        runner.prepare(run_spec(PaperRun("U1", h=2e-3), 1.0))


# ----------------------------------------------------------------------------- outcomes


def test_j_over_the_papers_horizon_equals_the_direct_simulation(runner):
    """Oracle: the same scenario simulated directly, J by SimulationResult.cost."""
    from orchestrator.simulate import simulate

    out, = _serial(runner).run([PaperRun("U2", T=SHORT)])
    assert out.status == "ok" and math.isinf(out.J)          # did not reach t = 10
    full, = _serial(runner).run([PaperRun("U2", True, "compat", T=PAPER_T, keep=True)])
    direct = simulate("paper", {"controller.discretization": "compat",
                                "simulation.integrator": "euler"}, controller="U2")
    assert full.J == pytest.approx(direct.cost("trapezoid"), rel=1e-12)
    assert math.isnan(full.J_other)                          # compat: one rule only
    assert full.stable and full.decay < 0.5
    assert len(full.df) <= execution.KEPT_ROWS + 1 and full.df["time"].iloc[-1] == PAPER_T


def test_a_run_without_a_result_is_one_fmu_error_naming_it():
    record = {"status": "worker_died", "error": "worker process died (exit code -9)\nmore",
              "attrs": {}}
    with pytest.raises(FMUError, match=r"U1 no dwell \(exact, h = 0.001.*worker_died: "
                                       r"worker process died \(exit code -9\)$"):
        execution.outcome_of(PaperRun("U1", False), record, None)


def test_the_published_runs_are_batch_runs_with_their_own_engine(runner):
    spec = published_specs(execution_plan())[0]
    task = runner.prepare(run_spec(spec, 1.0))
    assert task.fmu == PUBLISHED_ENGINE
    out, = _serial(runner).run([spec])
    assert out.status == "ok" and len(out.df) == int(round(PAPER_T / spec.h)) + 1
    assert out.J == pytest.approx(368.0, rel=5e-3)           # the paper's Table 1, U1


def execution_plan():
    from orchestrator.reproduce.plan import FAST

    return FAST


# ----------------------------------------------------------------------------- resume cache


def _outcome(spec, J=1.0, df=None):
    return RunOutcome(spec, "ok", J, math.nan, 0.1, True, 0.5, df, "")


def test_cache_round_trips_an_outcome_and_its_frame(tmp_path):
    cache = RunCache(tmp_path)
    spec = PaperRun("U1", keep=True)
    df = pd.DataFrame({"time": [0.0, 1.0], "x[1]": [1.0, 0.5]})
    assert cache.get("id1", spec) is None
    cache.put("id1", _outcome(spec, 367.87, df))
    hit = cache.get("id1", spec)
    assert hit.J == 367.87 and math.isnan(hit.J_other) and hit.stable
    pd.testing.assert_frame_equal(hit.df, df)
    assert cache.get("id1", PaperRun("U1")).J == 367.87     # keep does not change the run
    assert cache.get("id2", spec) is None


def test_a_kept_spec_is_not_served_by_an_entry_without_its_frame(tmp_path):
    cache = RunCache(tmp_path)
    cache.put("id", _outcome(PaperRun("U1")))
    assert cache.get("id", PaperRun("U1", keep=True)) is None
    assert cache.get("id", PaperRun("U1")) is not None


def test_a_damaged_cache_entry_is_ignored_with_a_warning(tmp_path, caplog):
    cache = RunCache(tmp_path)
    cache.put("id", _outcome(PaperRun("U2")))
    path = tmp_path / "id.json"
    path.write_text(json.dumps({"status": "ok"}))            # truncated: fields missing
    with caplog.at_level(logging.WARNING):
        assert cache.get("id", PaperRun("U2")) is None
    assert str(path) in caplog.text and "running it again" in caplog.text


def test_a_rerun_reuses_finished_runs_and_a_changed_case_recomputes(tmp_path, runner):
    # T > D: the true delay (990 steps instead of 1000) changes the closed loop
    first = _serial(runner, RunCache(tmp_path))
    a, b = first.run([PaperRun("U1", T=LONGER), PaperRun("U2", T=LONGER)])
    assert len(first.simulated) == 2 and first.reused == []
    again = _serial(runner, RunCache(tmp_path))
    a2, b2, c = again.run([PaperRun("U1", T=LONGER), PaperRun("U2", T=LONGER),
                           PaperRun("U2", T=LONGER, delay_steps=990)])   # a changed case
    assert again.reused == [PaperRun("U1", T=LONGER), PaperRun("U2", T=LONGER)]
    assert again.simulated == [PaperRun("U2", T=LONGER, delay_steps=990)]
    assert (a2.decay, b2.decay, a2.status) == (a.decay, b.decay, a.status)
    assert c.decay != b.decay


def test_each_configuration_runs_once_and_a_kept_copy_wins(runner):
    r = _serial(runner)
    out = r.run([PaperRun("U1", T=SHORT), PaperRun("U1", T=SHORT, keep=True),
                 PaperRun("U1", T=SHORT)])
    assert r.simulated == [PaperRun("U1", T=SHORT, keep=True)]
    assert all(o is out[0] for o in out) and out[0].df is not None
    r.run([PaperRun("U1", T=SHORT)])
    assert len(r.simulated) == 1                             # known: not run again


# ----------------------------------------------------------------------------- progress


def test_each_batch_has_a_bar_whose_total_never_changes(monkeypatch, runner):
    import tqdm

    monkeypatch.setattr(tqdm, "tqdm", RecordingBar)
    RecordingBar.made = []
    r = _serial(runner, progress=True)
    r.run([PaperRun(c, T=0.2) for c in ("U1", "U2", "exact")], "one")
    r.run([PaperRun("U1", T=0.2), PaperRun("U1", T=0.3)], "two")    # one known already
    assert [bar.total for bar in RecordingBar.made] == [3, 1]
    for bar in RecordingBar.made:
        assert set(bar.totals) == {bar.total} and bar.n == bar.total


# ----------------------------------------------------------------------------- processes


@pytest.mark.slow
def test_worker_processes_give_the_serial_numbers_and_serve_every_batch(runner):
    specs = [PaperRun("U1", T=SHORT), PaperRun("exact", T=SHORT, extended=True)]
    serial = _serial(runner).run(specs)
    with Runner(runner, 1.0, executor="processes", workers=2) as r:
        first = r.run(specs[:1])
        second = r.run(specs[1:])
    for a, b in zip(serial, first + second):
        assert (a.status, a.decay, a.stable) == (b.status, b.decay, b.stable)
    tasks = [runner.prepare(run_spec(s, 1.0)) for s in specs]
    with open_executor("processes", runner, workers=1) as run:
        pids = [out.record["pid"] for t in tasks for arrived in run([t]) for out in arrived]
    assert pids[0] == pids[1]                                # one worker for both batches


class BlasProbe(PaperRunner):
    """A PaperRunner that also reports the BLAS threads of the process it runs in."""

    def __call__(self, task):
        from threadpoolctl import threadpool_info

        result = super().__call__(task)
        result.attrs["blas_threads"] = max([p["num_threads"] for p in threadpool_info()
                                            if p.get("user_api") == "blas"] or [-1])
        return result


@pytest.mark.slow
def test_workers_run_blas_on_one_thread(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")       # what the workers must not inherit
    probe = BlasProbe()
    task = probe.prepare(run_spec(PaperRun("U1", T=0.1), 1.0))
    with open_executor("processes", probe, workers=1) as run:
        (out,), = run([task])
    assert out.record["status"] == "ok"
    assert out.record["attrs"]["blas_threads"] == 1


def test_the_runs_execute_on_the_batch_executor(runner, monkeypatch):
    """Reproduce has no pool of its own: every run goes through batch's open_executor
    and its tasks through batch's execute (the record carries the batch run id)."""
    import orchestrator.batch.executors as executors

    opened, real = [], executors.open_executor

    def spy(executor, run_with, **kw):
        opened.append((executor, run_with))
        return real(executor, run_with, **kw)

    monkeypatch.setattr(executors, "open_executor", spy)
    spec = PaperRun("U1", T=SHORT)
    with _serial(runner) as r:
        outcome, = r.run([spec])
    assert opened == [("serial", runner)]
    assert outcome.status == "ok" and r.simulated == [spec]


@pytest.mark.parametrize("damage", ["frame byte", "scalar"])
def test_a_cache_entry_changed_in_place_is_not_trusted(tmp_path, caplog, damage):
    """A changed byte that keeps every file readable (the frame's size unchanged, or a J
    edited in the JSON) is caught by the digests the entry was stored with."""
    cache = RunCache(tmp_path)
    spec = PaperRun("U1", keep=True)
    cache.put("id", _outcome(spec, 367.87, pd.DataFrame({"x[1]": [1.0, 0.5, 0.25]})))
    if damage == "frame byte":
        frame = tmp_path / "id.parquet"
        data = bytearray(frame.read_bytes())
        data[len(data) // 2] ^= 0x01
        frame.write_bytes(bytes(data))
    else:
        meta = tmp_path / "id.json"
        meta.write_text(meta.read_text().replace("367.87", "367.97"))
    with caplog.at_level(logging.WARNING):
        assert cache.get("id", spec) is None
    assert "running it again" in caplog.text
