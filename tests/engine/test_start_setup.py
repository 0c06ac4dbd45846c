"""``CoSimulation`` checks and derives a run's start values once per distinct set.

Oracle: a fresh ``CoSimulation`` (empty cache) running the same task; the attrs of a run
served from the cache -- start values, plant, D, versions, the controller -- are the same
JSON text, key order included, and a cached run's own attrs are fresh objects, so a change
to one result's attrs cannot reach another's. A new set of start values is checked again.
"""

from __future__ import annotations

import json

import pytest

from orchestrator.batch import montecarlo_specs
from orchestrator.batch.runner import (
    ScenarioRunner,
    clear_caches,
    cosimulation,
    design,
    simulate_task,
)
from orchestrator.cosim import CoSimulation
from swdelay.errors import ConfigurationError


def _tasks(engine):
    specs = montecarlo_specs("paper", 2, controllers=("U2",), seed=5,
                             overrides={"simulation.T": 0.5}, engine=engine)
    runner = ScenarioRunner()
    return [runner.prepare(s) for s in specs]


def _text(result) -> str:
    attrs = {k: v for k, v in result.attrs.items() if k != "wall_time_s"}
    return json.dumps(attrs)


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_cached_start_setup_gives_the_uncached_attrs(engine):
    tasks = _tasks(engine)
    fresh = {}
    for task in tasks:
        clear_caches()
        fresh[task.run_id] = _text(simulate_task(task))
    clear_caches()
    first, second = (simulate_task(t) for t in tasks)
    cosim, _ = cosimulation(tasks[0])
    assert len(cosim._setups) == 1              # one set of start values, checked once
    assert _text(first) == fresh[tasks[0].run_id]
    assert _text(second) == fresh[tasks[1].run_id]
    assert first.attrs["plant"] is not second.attrs["plant"]
    assert first.attrs["start_values"] is not second.attrs["start_values"]
    first.attrs["plant"]["A"][0][0][0] = 99.0
    assert simulate_task(tasks[0]).attrs["plant"]["A"][0][0][0] != 99.0
    clear_caches()


def test_new_start_values_are_checked_again():
    task = _tasks("python")[0]
    clear_caches()
    plan, (cosim, _) = design(task), cosimulation(task)
    signal = plan.scenario.signal()
    controller = plan.python(signal)
    good = plan.start_values
    cosim.run(controller, signal, 1e-3, 0.01, start_values=good)
    with pytest.raises(ConfigurationError, match="no_such_variable"):
        cosim.run(controller, signal, 1e-3, 0.01, start_values={**good, "no_such_variable": 1})
    assert float(good["D"]).is_integer()       # paper: D = 1.0
    as_int = {**good, "D": int(good["D"])}      # 1 and 1.0: equal keys, not equal JSON
    a = cosim.run(controller, signal, 1e-3, 0.01, start_values=as_int)
    with CoSimulation(cosim.fmu_path) as other:
        b = other.run(controller, signal, 1e-3, 0.01, start_values=as_int)
    assert json.dumps(a.attrs["start_values"]) == json.dumps(b.attrs["start_values"])
    assert a.attrs["start_values"]["D"] == 1 and isinstance(a.attrs["start_values"]["D"], int)
    clear_caches()
