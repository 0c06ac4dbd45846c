"""One call from a scenario to a :class:`SimulationResult`: build the FMU, the controller, run."""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported lazily: ``import orchestrator`` must stay light
    from orchestrator.cosim import CoSimulation
    from orchestrator.results import SimulationResult


def _spec_start_values(spec) -> dict[str, Any]:
    return dict(spec.start_values())


#: Bytes per recorded float, and how many copies of the recording exist at the peak (the
#: loop's preallocated arrays, the DataFrame built from them, one transient copy).
_FLOAT_BYTES, _COPIES = 8, 3


def memory_estimate(scenario) -> int:
    """Bytes a run of ``scenario`` needs at its peak, from T / h and the recorded columns.

    One row per grid point (K + 1 = T / h + 1 rows) with ``time``, ``x[1..n]``,
    ``u[1..m]``, ``u_delayed[1..m]``, ``sigma``, ``tau`` and ``P[1..n]``, held about
    three times (recording, DataFrame, a copy while the result is built).
    """
    n, m = scenario.n_states, scenario.n_inputs
    columns = 3 + 2 * n + 2 * m
    return (scenario.simulation.n_steps + 1) * columns * _FLOAT_BYTES * _COPIES


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (``MemAvailable``), if known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(scenario) -> int:
    """Raise :class:`ConfigurationError` when a run would not fit in the available memory.

    Returns
    -------
    int
        The estimate in bytes (:func:`memory_estimate`).
    """
    from swdelay.errors import ConfigurationError

    need, free = memory_estimate(scenario), available_memory()
    if free is not None and need > 0.8 * free:
        sim = scenario.simulation
        raise ConfigurationError(
            f"simulation.T = {sim.T:g} with h = {sim.h:g} records {sim.n_steps + 1:,} rows, "
            f"about {need / 2**30:.1f} GiB at peak, but only {free / 2**30:.1f} GiB are "
            "available; shorten T or enlarge h")
    return need


log = logging.getLogger(__name__)


class _Progress:
    """The controller, unchanged, with a tqdm bar advanced every ``every`` calls.

    The loop calls the controller once per grid point, so its calls count the steps; all
    other attributes are the controller's own.
    """

    def __init__(self, controller, bar, every: int):
        self._controller, self._bar, self._every, self._calls = controller, bar, every, 0

    def __call__(self, *args, **kwargs):
        self._calls += 1
        if self._calls % self._every == 0:
            self._bar.update(self._every)
        return self._controller(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self._controller, name)


def simulate(scenario, overrides: Mapping[str, Any] | list[str] | None = None, *,
             controller: str | None = None, use_dwell_time: bool | None = None,
             cosim: CoSimulation | None = None, progress: bool = False,
             engine: str = "python", controller_fmu: bool = False,
             **keyword_overrides) -> SimulationResult:
    """Simulate a scenario in closed loop through the plant FMU.

    Parameters
    ----------
    scenario : Scenario, str or path-like
        A scenario, a TOML path or a shipped name (``"paper"``).
    overrides : mapping or list of "key=value", optional
        Scenario overrides (``{"simulation.integrator": "euler"}``).
    controller : str, optional
        Shortcut for ``controller.type`` (U1, U2, exact, state-feedback, single-mode).
    use_dwell_time : bool, optional
        Shortcut for ``controller.use_dwell_time``.
    cosim : CoSimulation, optional
        Reuse an open co-simulation (its FMU must have the scenario's dimensions); by default
        the cached plant FMU for the scenario is opened and closed again.
    progress : bool
        Show a tqdm bar on stderr once the run has lasted 2 s (Python engine only: the
        compiled engine makes no Python call per step).
    engine : {"python", "compiled"}
        The loop (:meth:`CoSimulation.run`): the Python reference, or the whole run in one
        C call with the controller's C twin (:mod:`orchestrator.engine`).
    controller_fmu : bool
        Step the controller as its C FMU (``swdelay build-controller-fmu``, through
        :class:`orchestrator.fmu_controller.FMUController`) instead of the Python object
        (Python engine only).
    **keyword_overrides
        More overrides with ``__`` for the dot: ``simulation__integrator="euler"``.

    Returns
    -------
    SimulationResult
        With ``attrs["scenario"]`` (the validated scenario as a dict) and
        ``attrs["signal"]`` (its instants and modes). Its stability verdict is
        :meth:`SimulationResult.stability`.

    Raises
    ------
    ConfigurationError
        Invalid scenario or overrides, or a horizon whose recording would not fit in the
        available memory (:func:`check_memory`).
    """
    from orchestrator.cosim import CoSimulation, one_blas_thread
    from orchestrator.engine import check_engine
    from orchestrator.results import to_jsonable
    from orchestrator.scenario import Scenario

    check_engine(engine)
    scenario = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
    changes = _collect_overrides(overrides, controller, use_dwell_time, keyword_overrides)
    if changes:
        scenario = scenario.with_overrides(changes)
    check_memory(scenario)
    spec = scenario.plant_spec()
    signal = scenario.signal()
    with one_blas_thread():
        ctrl = scenario.controller(signal=signal)
    if controller_fmu:
        from fmus.controller.fmu import controller_fmu as build_controller_fmu
        from orchestrator.fmu_controller import FMUController

        ctrl = FMUController(build_controller_fmu(ctrl.describe(), spec.u_history))
    attrs = {"scenario": to_jsonable(scenario.to_dict()),
             "signal": {"instants": signal.instants.tolist(), "modes": signal.modes.tolist()}}
    own = cosim is None
    if own:
        from fmus import plant_fmu

        cosim = CoSimulation(plant_fmu(spec))
    bar = None
    if progress and engine == "python":
        from tqdm import tqdm

        steps = scenario.simulation.n_steps + 1
        bar = tqdm(total=steps, unit="step", unit_scale=True, delay=2.0, leave=False,
                   desc=scenario.name or "simulate", dynamic_ncols=True)
        ctrl = _Progress(ctrl, bar, max(1, steps // 1000))
    log.debug("simulating %s: %d steps of h = %g", scenario.name or "scenario",
              scenario.simulation.n_steps, scenario.simulation.h)
    try:
        return cosim.run(ctrl, signal, scenario.simulation.h, scenario.simulation.T,
                         start_values=_spec_start_values(spec),
                         u_history=list(scenario.plant.u_history),
                         timeout=scenario.simulation.timeout, attrs=attrs, engine=engine)
    finally:
        if bar is not None:
            bar.close()
        if own:
            cosim.close()


def _collect_overrides(overrides, controller, use_dwell_time, keyword_overrides):
    if overrides is None:
        items: list = []
    elif isinstance(overrides, Mapping):
        items = list(overrides.items())
    else:
        items = list(overrides)
    items += [(key.replace("__", "."), value) for key, value in keyword_overrides.items()]
    if controller is not None:
        items.append(("controller.type", controller))
    if use_dwell_time is not None:
        items.append(("controller.use_dwell_time", bool(use_dwell_time)))
    return items
