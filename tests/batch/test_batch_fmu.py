"""Batches of the real pipeline (scenario -> plant FMU -> CoSimulation) on short horizons."""

import math

import numpy as np
import pandas as pd
import pytest

from orchestrator.batch import (
    RunSpec,
    ScenarioRunner,
    monte_carlo_signal,
    montecarlo_specs,
    run_batch,
)
from orchestrator.batch.runner import scenario_of
from orchestrator.store import RunStore
from swdelay.errors import ConfigurationError

SHORT = {"simulation.T": 1.0}


def prepare_spec(spec):
    return ScenarioRunner().prepare(spec)


def load_scenario(spec):
    return scenario_of(ScenarioRunner().content(spec.scenario)[0], spec)


def _j_by_id(out_dir):
    return {rid: r["J"] for rid, r in RunStore(out_dir).records().items()}


def test_prepare_is_deterministic_and_invalid_specs_get_ids():
    a = prepare_spec(RunSpec("paper", {"plant.D": 1.0}))
    b = prepare_spec(RunSpec("paper", {"plant.D": 1.0}))
    assert a.run_id == b.run_id and len(a.run_id) == 64
    assert len(a.fmu) == 64 and a.info["dims"] == (2, 1, 3)
    assert prepare_spec(RunSpec("paper", {"plant.D": 1.001})).run_id != a.run_id
    with pytest.raises(ConfigurationError, match="plant.D"):
        prepare_spec(RunSpec("paper", {"plant.D": -1.0}))
    with pytest.raises(ConfigurationError, match="no such file"):
        prepare_spec(RunSpec("no-such-scenario"))


def test_a_scenario_is_read_once_and_validated_once_per_set_of_overrides(monkeypatch):
    """Issue 10, seen 8: spec preparation was a full Scenario.load per run. The real
    functions are wrapped only to count their calls."""
    import orchestrator.batch.runner as runner_module

    calls = {"content": 0, "validate": 0}
    for name, key in (("scenario_content", "content"), ("scenario_of", "validate")):
        real = getattr(runner_module, name)

        def counted(*args, _real=real, _key=key):
            calls[_key] += 1
            return _real(*args)

        monkeypatch.setattr(runner_module, name, counted)
    specs = montecarlo_specs("paper", 40, controllers=("U1", "U2", "exact"), seed=2,
                             no_dwell_too=True)
    runner = ScenarioRunner()
    tasks = [runner.prepare(s) for s in specs]
    assert len({t.run_id for t in tasks}) == 200
    assert calls == {"content": 1, "validate": 5}       # 1 file, 5 controller variants
    assert len({id(t.content) for t in tasks}) == 1      # one content shared by all


def test_monte_carlo_signal_respects_the_dwell_bounds_and_grid():
    spec = RunSpec("paper", SHORT, seed=4, sample=2)
    scenario = load_scenario(spec)
    sig = monte_carlo_signal(scenario, spec)
    assert sig == monte_carlo_signal(scenario, RunSpec("paper", seed=4, sample=2)
                                     .with_overrides(**SHORT))
    assert sig.problems(0.9, 3.0, 3, horizon=scenario.simulation.T + 1.0) == []
    assert sig.on_grid(1e-3) and sig.instants[-1] < 2.0
    other = monte_carlo_signal(scenario, RunSpec("paper", SHORT, seed=4, sample=3))
    assert other != sig


@pytest.mark.slow
def test_processes_and_dask_give_bitwise_identical_j(tmp_path):
    specs = montecarlo_specs("paper", 3, controllers=("U1", "U2", "exact"), seed=1,
                             overrides={"simulation.T": 1.5})
    procs = run_batch(specs, executor="processes", workers=2, out_dir=tmp_path / "p")
    dask = run_batch(specs, executor="dask", workers=2, out_dir=tmp_path / "d")
    assert procs.statuses == dask.statuses == {"ok": 9}
    j_p, j_d = _j_by_id(tmp_path / "p"), _j_by_id(tmp_path / "d")
    assert set(j_p) == set(j_d) and len(j_p) == 9
    for rid, value in j_p.items():
        assert value.hex() == j_d[rid].hex(), rid
    # same signal for every controller of one sample: one pair_key per sample
    table = pd.read_parquet(tmp_path / "p" / "runs.parquet")
    assert table.groupby("sample")["pair_key"].nunique().eq(1).all()
    assert table["pair_key"].nunique() == 3


@pytest.mark.slow
def test_injected_model_failures_are_recorded_and_the_rest_finishes(tmp_path):
    good = montecarlo_specs("paper", 2, controllers=("U1", "U2"), seed=2, overrides=SHORT)
    bad = {"diverged": RunSpec("paper", {**SHORT, "plant.max_state_norm": 3.0}),
           "mismatch": RunSpec("paper", {"simulation.T": 4.0, "controller.delay": 0.3,
                                         "plant.max_state_norm": 50.0})}
    report = run_batch(good + list(bad.values()), executor="processes", workers=2,
                       out_dir=tmp_path, store="full")
    records = RunStore(tmp_path).records()
    assert len(records) == report.total == 6
    status = {k: records[prepare_spec(s).run_id] for k, s in bad.items()}
    for key in ("diverged", "mismatch"):
        rec = status[key]
        assert rec["status"] == "diverged", rec["error"]
        assert rec["J"] is None and rec["attempts"] == 1 and rec["series"]
    assert report.statuses["ok"] == 4
    oks = [r for r in records.values() if r["status"] == "ok"]
    assert all(math.isfinite(r["J"]) and r["J"] > 0 for r in oks)
    df = pd.read_parquet(tmp_path / oks[0]["series"])
    assert df["time"].iloc[-1] == pytest.approx(1.0) and np.isfinite(df["x[1]"]).all()


def test_one_cosimulation_per_fmu_and_process_reused_across_runs(tmp_path):
    from orchestrator.batch import runner

    specs = montecarlo_specs("paper", 2, controllers=("U1", "exact"), seed=6,
                             overrides={"simulation.T": 0.3})
    run_batch(specs[:1], out_dir=tmp_path)
    (fmu,) = {prepare_spec(s).fmu for s in specs}
    cosim, _ = runner._COSIMS[fmu]
    unzipped = cosim._unzipdir
    report = run_batch(specs, out_dir=tmp_path)
    assert report.executed == 3 and report.statuses == {"ok": 4}
    assert runner._COSIMS[fmu][0] is cosim and cosim._unzipdir == unzipped
    pids = {r["pid"] for r in RunStore(tmp_path).records().values()}
    assert len(pids) == 1
