"""One call from a scenario to a :class:`SimulationResult`: build the FMU, the controller, run."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported lazily: ``import orchestrator`` must stay light
    from orchestrator.cosim import CoSimulation
    from orchestrator.results import SimulationResult


def _spec_start_values(spec) -> dict[str, Any]:
    values = spec.start_values
    return dict(values() if callable(values) else values)


def simulate(scenario, overrides: Mapping[str, Any] | list[str] | None = None, *,
             controller: str | None = None, use_dwell_time: bool | None = None,
             cosim: CoSimulation | None = None, **keyword_overrides) -> SimulationResult:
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
    **keyword_overrides
        More overrides with ``__`` for the dot: ``simulation__integrator="euler"``.

    Returns
    -------
    SimulationResult
        With ``attrs["scenario"]`` (the validated scenario as a dict) and
        ``attrs["signal"]`` (its instants and modes).
    """
    from orchestrator.cosim import CoSimulation
    from orchestrator.results import to_jsonable
    from orchestrator.scenario import Scenario

    scenario = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
    changes = _collect_overrides(overrides, controller, use_dwell_time, keyword_overrides)
    if changes:
        scenario = scenario.with_overrides(changes)
    spec = scenario.plant_spec()
    signal = scenario.signal()
    ctrl = scenario.controller(signal=signal)
    attrs = {"scenario": to_jsonable(scenario.to_dict()),
             "signal": {"instants": signal.instants.tolist(), "modes": signal.modes.tolist()}}
    own = cosim is None
    if own:
        from fmus import plant_fmu

        cosim = CoSimulation(plant_fmu(spec))
    try:
        return cosim.run(ctrl, signal, scenario.simulation.h, scenario.simulation.T,
                         start_values=_spec_start_values(spec),
                         u_history=list(scenario.plant.u_history),
                         timeout=scenario.simulation.timeout, attrs=attrs)
    finally:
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
