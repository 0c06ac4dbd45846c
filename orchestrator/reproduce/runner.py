"""The reproduction's runs as :mod:`orchestrator.batch` tasks: a :class:`PaperRunner`.

A :class:`~orchestrator.reproduce.plan.PaperRun` becomes a batch
:class:`~orchestrator.batch.RunSpec` on the shipped ``paper`` scenario (:func:`run_spec`:
its ``--set`` overrides, the horizon included), so a reproduction run has a batch run id
(the scenario's content, the overrides, the plant FMU's and the code's identity) and runs on
any executor of :func:`orchestrator.batch.executors.open_executor`.

:class:`PaperRunner` has the runner protocol of
:class:`~orchestrator.batch.ScenarioRunner`: ``prepare(spec) -> Task`` on the driver and
``runner(task) -> SimulationResult`` on the workers. Its scenario contents are the paper
scenario as shipped (:data:`PAPER`) and the same scenario with the paper's signal continued
by the random dwell-admissible signal of the mismatch study (:data:`EXTENDED`), inlined as
``signal.instants``/``signal.modes``: the worker reads no file. The worker simulates the task
exactly as a batch does (:func:`orchestrator.batch.runner.simulate_task`) and adds what
the reproduction reports besides the batch record: J over the paper's [0, 10] by the run's
own rule and by the other one (:func:`paper_costs`), in ``attrs``.

The oracle of the ``compat`` pipeline, the NumPy transcription of the published scripts
(:mod:`orchestrator.published`), runs the same way (:data:`PUBLISHED`, :func:`published_result`):
its run id names :data:`PUBLISHED_ENGINE` where the others name the plant FMU.
"""

from __future__ import annotations

import contextlib
import logging
import math

from orchestrator.batch.identity import fmu_identity
from orchestrator.batch.runner import scenario_content, scenario_of, simulate_task
from orchestrator.batch.spec import RunSpec, digest_of
from orchestrator.batch.tasks import Task
from orchestrator.reproduce.plan import PAPER_T, PaperRun, scenario_overrides
from swdelay.errors import ConfigurationError

#: Scenario source of the runs on the paper's own signal.
PAPER = "paper"
#: Scenario source of the runs on the paper's signal continued at random (mismatch study).
EXTENDED = "paper, extended signal"
#: Scenario source of the runs of the published algorithm (no FMU).
PUBLISHED = "paper, published algorithm"
#: What runs a :data:`PUBLISHED` task, in the place of the plant FMU's identity.
PUBLISHED_ENGINE = "orchestrator.published (NumPy transcription of the published scripts)"

#: ``attrs`` keys of the two J over [0, PAPER_T] a worker adds to each result.
J_KEY, J_OTHER_KEY = "reproduce_J", "reproduce_J_other"


def run_spec(run: PaperRun, D_c: float) -> RunSpec:
    """The batch :class:`RunSpec` of a :class:`PaperRun` (``keep`` is not part of it).

    Parameters
    ----------
    run : PaperRun
    D_c : float
        The controller's delay (the paper scenario's D).
    """
    overrides = scenario_overrides(run, D_c) | {"simulation.T": run.T}
    source = PUBLISHED if run.published else EXTENDED if run.extended else PAPER
    return RunSpec(source, tuple(overrides.items()))


def cost_rules(discretization: str) -> tuple[str, str | None]:
    """(own, other) J rule of a run: trapezoid for ``compat`` (the scripts' rule, no other),
    exact otherwise (with the trapezoid rule for the report)."""
    return ("trapezoid", None) if discretization == "compat" else ("exact", "trapezoid")


def paper_costs(result, h: float, discretization: str) -> tuple[float, float]:
    """J (141) over [0, PAPER_T] by the run's own rule and by the other one.

    ``inf`` (and NaN) when the run did not reach t = PAPER_T; NaN for the other rule of a
    ``compat`` run. The run's horizon may be longer (mismatch runs): only its first
    PAPER_T / h + 1 rows count.
    """
    from orchestrator.results import SimulationResult

    rows = int(round(PAPER_T / h)) + 1
    head = SimulationResult(result.df.iloc[:rows], result.attrs, result.status)
    if len(head.df) != rows:
        return math.inf, math.nan
    own, other = cost_rules(discretization)
    J_other = head.cost(other, partial=True) if other else math.nan
    return float(head.cost(own, partial=True)), float(J_other)


@contextlib.contextmanager
def _fmu_log_silenced():
    """The FMU's error log off during a run: mismatch runs diverge on purpose, and each
    run's status and message are kept in its record."""
    logger = logging.getLogger("swdelay.fmu")
    saved = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(saved)


class PaperRunner:
    """Prepare the reproduction's run specs on the driver and simulate them on workers.

    Parameters
    ----------
    extended : SwitchingSignal, optional
        The paper's signal continued at random (:func:`~orchestrator.reproduce.plan.
        extended_signal`), for the specs whose scenario is :data:`EXTENDED`.
    """

    def __init__(self, extended=None):
        content = scenario_content(PAPER)
        self._contents = {PAPER: (content, digest_of(content))}
        self._contents[PUBLISHED] = self._contents[PAPER]
        if extended is not None:
            signal = {k: v for k, v in content["signal"].items()
                      if k not in ("file", "instants", "modes")}
            signal |= {"instants": [float(t) for t in extended.instants],
                       "modes": [int(m) for m in extended.modes]}
            longer = content | {"signal": signal}
            self._contents[EXTENDED] = (longer, digest_of(longer))
        self._info: dict[tuple, dict] = {}

    def __getstate__(self):
        return {}  # a worker simulates from the task's content alone

    def __setstate__(self, state):
        self._contents, self._info = {}, {}

    def prepare(self, spec: RunSpec) -> Task:
        """The :class:`~orchestrator.batch.Task` of ``spec``.

        Raises
        ------
        ConfigurationError
            For a scenario source other than :data:`PAPER` and :data:`EXTENDED`, or
            overrides that make the scenario invalid.
        """
        if spec.scenario not in self._contents:
            raise ConfigurationError(f"scenario: {spec.scenario!r} is not one of the "
                                     f"reproduction's ({', '.join(self._contents)})")
        content, sha = self._contents[spec.scenario]
        key = (spec.scenario, spec.overrides)
        if key not in self._info:
            scenario = scenario_of(content, spec)
            c, dims = scenario.controller_config, tuple(scenario.plant.dims)
            fmu = PUBLISHED_ENGINE if spec.scenario == PUBLISHED else fmu_identity(dims)
            self._info[key] = {"controller": c.type, "use_dwell_time": c.use_dwell_time,
                               "dims": dims, "T": scenario.simulation.T,
                               "cost_method": cost_rules(c.discretization)[0], "fmu": fmu}
        info = self._info[key]
        return Task.make(spec, content, info["fmu"], info, sha)

    def __call__(self, task: Task):
        """Simulate one task as a batch does; add J over [0, PAPER_T] to its attrs."""
        if task.spec.scenario == PUBLISHED:
            return published_result(task)
        with _fmu_log_silenced():
            result = simulate_task(task)
        overrides = task.spec.override_dict
        J, J_other = paper_costs(result, float(overrides["simulation.h"]),
                                 overrides["controller.discretization"])
        result.attrs[J_KEY], result.attrs[J_OTHER_KEY] = J, J_other
        return result


def published_result(task: Task):
    """Run :func:`orchestrator.published.simulate_published` for a :data:`PUBLISHED` task.

    Returns
    -------
    SimulationResult
        ``time``, ``x[i]`` (x_0 .. x_K) and ``u[i]`` (u_0 .. u_{K-1}, and 0 in the last
        row, which no quadrature uses); ``attrs`` carry the published J (its own trapezoid
        rule, :meth:`~orchestrator.published.PublishedRun.cost`) under :data:`J_KEY`.
    """
    import numpy as np
    import pandas as pd

    from orchestrator.published import simulate_published
    from orchestrator.results import SimulationResult, input_names, state_names

    scenario = scenario_of(task.content, task.spec)
    settings, sim = scenario.controller_config, scenario.simulation
    K = scenario.gains()
    A_bar, B_bar, K_bar = scenario.averages(K)
    D, h, T = scenario.plant.D, sim.h, sim.T
    sigma = scenario.signal().modes_on_grid(h, int(round((T + D) / h)) + 2)
    run = simulate_published(scenario.plant.A, scenario.plant.B, K, sigma,
                             controller=settings.type, D=D, h=h, T=T,
                             tau_d=scenario.signal_config.tau_d,
                             x0=np.array(scenario.plant.x0),
                             use_dwell_time=settings.use_dwell_time,
                             A_bar=A_bar, B_bar=B_bar, K_bar=K_bar)
    n, m = run.x.shape[1], run.u.shape[1]
    u = np.vstack([run.u, np.zeros((1, m))])
    data = {"time": np.arange(len(run.x)) * h}
    data.update(zip(state_names(n), run.x.T))
    data.update(zip(input_names(m), u.T))
    attrs = {"h": h, "T": T, "engine": PUBLISHED_ENGINE, J_KEY: run.cost(),
             J_OTHER_KEY: math.nan}
    return SimulationResult(pd.DataFrame(data), attrs, "ok")
