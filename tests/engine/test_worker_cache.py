"""A batch worker's cached design (orchestrator/batch/runner.py, ``Design``) changes nothing.

Oracle: the same task simulated with every worker cache cleared first (the controller
designed, its tables and compiled twin built from scratch for that run). With the caches
warm -- the controller of another sample reused, the exact predictor's twin rebuilt by
``CompiledController.with_signal`` from the first sample's -- every record number and
every recorded series is bit-for-bit the same, and so is the controller description
stored with the series. Samples are run out of order so that a cached object always
carries another sample's history first.
"""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.batch import montecarlo_specs
from orchestrator.batch.runner import ScenarioRunner, clear_caches, simulate_task
from orchestrator.batch.tasks import result_record
from swdelay.errors import ConfigurationError

NUMBERS = ("J", "J_trapezoid", "final_state_norm", "max_state_norm", "initial_state_norm",
           "decay_ratio", "stable", "status")


def _tasks(engine: str, store: str):
    specs = montecarlo_specs("paper", 3, controllers=("U1", "U2", "exact"), seed=7,
                             overrides={"simulation.T": 1.5}, engine=engine)
    runner = ScenarioRunner()
    return [runner.prepare(spec).with_store(store) for spec in specs]


def _run(task):
    result = simulate_task(task)
    return result, result_record(task, result, 0.0)


@pytest.mark.parametrize("engine", ["python", "compiled"])
@pytest.mark.parametrize("store", ["summary", "full"])
def test_cached_design_equals_uncached_run_bitwise(engine, store):
    tasks = _tasks(engine, store)
    fresh = {}
    for task in tasks:
        clear_caches()
        fresh[task.run_id] = _run(task)
    clear_caches()
    order = tasks[3:] + tasks[:3]          # samples 1, 2, then 0: caches hold another's
    for task in order:
        result, record = _run(task)
        ref_result, ref_record = fresh[task.run_id]
        assert record["status"] == "ok"
        for key in NUMBERS:
            assert record[key] == ref_record[key], (task.spec.describe(), key)
        assert np.array_equal(result.x, ref_result.x)
        assert np.array_equal(result.u, ref_result.u)
        assert result.attrs["controller"] == ref_result.attrs["controller"]
        if store == "full":
            assert result.df.equals(ref_result.df)
            assert not np.isnan(result.df["P[1]"]).any()       # recorded for the series
        else:
            assert np.isnan(result.df["P[1]"]).all()           # not recorded for a summary
    clear_caches()


def test_exact_twin_follows_each_samples_signal():
    """The cached exact predictor's twin looks ahead in the sample's own signal."""
    tasks = [t for t in _tasks("compiled", "summary") if t.info["controller"] == "exact"]
    clear_caches()
    a, b = (simulate_task(t) for t in tasks[:2])
    assert a.attrs["controller"]["signal"] != b.attrs["controller"]["signal"]
    assert not np.array_equal(a.x, b.x)
    clear_caches()


def test_with_signal_is_refused_by_a_law_without_look_ahead():
    from benchmarks.measure import make_controller
    from benchmarks.systems import Case, random_signal, random_system
    from orchestrator.engine import compiled_twin

    case = Case(2, 1, 3, 10)
    system = random_system(case)
    twin = compiled_twin(make_controller("U1", case, system, random_signal(case, 1.0)))
    with pytest.raises(ConfigurationError, match=r"with_signal: the U1 controller does not "
                                                 r"look ahead"):
        twin.with_signal(random_signal(case, 1.0))
