"""A batch record's shortcuts give the numbers of the plain calls, bit for bit.

``result_record`` (orchestrator/batch/tasks.py) squares the states once for the norms and
the trapezoid J and computes the decay ratio once for the verdict. Oracle: the plain
calls, each from scratch -- ``np.linalg.norm(x, axis=1)``, ``SimulationResult.cost(
"trapezoid")``, ``decay_ratio`` and ``is_stable`` without precomputed arguments.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.batch import montecarlo_specs
from orchestrator.batch.runner import ScenarioRunner, clear_caches, simulate_task
from orchestrator.batch.tasks import result_record
from orchestrator.results import (
    decay_ratio,
    is_stable,
    squared_norms,
    state_norms,
    trapezoid_cost,
)


@pytest.mark.parametrize("n", [1, 2, 3, 7, 8, 9, 17, 40])
def test_state_norms_equal_numpy_norm_bitwise(n):
    rng = np.random.default_rng(n)
    x = rng.standard_normal((501, n)) * 10.0 ** rng.integers(-150, 150, (501, 1))
    x[7, 0], x[9, -1], x[11, 0] = np.inf, np.nan, -0.0
    ref = np.linalg.norm(x, axis=1)
    for got in (state_norms(x), state_norms(x, squared=squared_norms(x))):
        assert got.tobytes() == ref.tobytes()
    assert state_norms(x[:, ::-1]).tobytes() == np.linalg.norm(x[:, ::-1], axis=1).tobytes()


def test_trapezoid_cost_with_squares_equals_the_plain_rule():
    rng = np.random.default_rng(5)
    t = np.arange(301) * 0.01
    x, u = rng.standard_normal((301, 3)), rng.standard_normal((301, 2))
    u_prev = np.vstack([np.zeros((1, 2)), u[:-1]])
    trapz = lambda y: float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))  # noqa: E731
    ref = trapz(np.sum(x * x, axis=1)) + trapz(np.sum(u_prev * u_prev, axis=1))
    assert trapezoid_cost(t, x, u) == ref
    assert trapezoid_cost(t, x, u, squared_norms(x)) == ref
    assert math.isclose(ref, np.trapezoid(np.sum(x * x, axis=1) + np.sum(u_prev ** 2, axis=1), t))


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_record_equals_the_plain_calls(engine):
    specs = montecarlo_specs("paper", 2, controllers=("U1", "exact"), seed=3,
                             overrides={"simulation.T": 1.5}, engine=engine)
    runner = ScenarioRunner()
    clear_caches()
    for spec in specs:
        task = runner.prepare(spec)
        result = simulate_task(task)
        record = result_record(task, result, 0.0)
        norms = np.linalg.norm(result.x, axis=1)
        assert record["status"] == "ok"
        assert record["J_trapezoid"] == result.cost("trapezoid")
        assert record["J"] == result.cost("exact")
        assert record["initial_state_norm"] == float(norms[0])
        assert record["final_state_norm"] == float(norms[-1])
        assert record["max_state_norm"] == float(norms.max())
        assert record["decay_ratio"] == decay_ratio(result.time, result.x, 1.5)
        assert record["stable"] is is_stable(result.time, result.x, 1.5)
    clear_caches()
