"""Batch co-simulation: run specs, content-addressed run ids, executors, durable results.

- :mod:`~orchestrator.batch.spec`: :class:`RunSpec`, canonical JSON and run ids, the
  Monte Carlo and sweep spec builders;
- :mod:`~orchestrator.batch.identity`: what the run id says about the code and the FMU;
- :mod:`~orchestrator.batch.tasks`: the :class:`Task` a worker receives and the compact
  record it returns;
- :mod:`~orchestrator.batch.runner`: the default runner (scenario content -> plant FMU ->
  CoSimulation);
- :mod:`~orchestrator.batch.executors`: serial, a supervised process pool, Dask;
- :mod:`~orchestrator.batch.run`: :func:`run_batch`.

See ``docs/batch.md``.
"""

from orchestrator.batch.executors import EXECUTORS, WORKER_ENV
from orchestrator.batch.identity import code_identity, fmu_identity, package_version
from orchestrator.batch.run import BatchReport, prepare_tasks, run_batch
from orchestrator.batch.runner import ScenarioRunner, monte_carlo_signal, scenario_content
from orchestrator.batch.spec import (
    CONTROLLER_KEYS,
    RunSpec,
    canonical_json,
    check_controllers,
    digest_of,
    montecarlo_specs,
    parse_grid_values,
    parse_literal,
    run_id_of,
    sweep_specs,
)
from orchestrator.batch.tasks import Outcome, Task, execute

__all__ = ["BatchReport", "CONTROLLER_KEYS", "EXECUTORS", "Outcome",
           "RunSpec", "ScenarioRunner", "Task", "WORKER_ENV", "canonical_json",
           "check_controllers", "code_identity", "digest_of", "execute", "fmu_identity",
           "monte_carlo_signal", "montecarlo_specs", "package_version", "parse_grid_values",
           "parse_literal", "prepare_tasks", "run_batch", "run_id_of", "scenario_content",
           "sweep_specs"]
