"""Everything that runs: co-simulation loop, switching signals, scenarios, results, CLI.

Public API (imported lazily, so ``import orchestrator`` stays cheap)::

    from orchestrator import Scenario, SwitchingSignal, CoSimulation, PortMap
    from orchestrator import SimulationResult, simulate

    result = simulate("paper", controller="U2", use_dwell_time=False)
    result.cost(), result.cost("trapezoid"), result.status, result.df
"""

from __future__ import annotations

import importlib

# Eager on purpose: importing the submodule ``orchestrator.simulate`` would otherwise bind
# the package attribute ``simulate`` to the module instead of the function.
from orchestrator.simulate import simulate as simulate

_EXPORTS = {
    "SwitchingSignal": "orchestrator.signals",
    "Scenario": "orchestrator.scenario",
    "CoSimulation": "orchestrator.cosim",
    "PortMap": "orchestrator.cosim",
    "SimulationResult": "orchestrator.results",
}

__all__ = sorted([*_EXPORTS, "simulate"])


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'orchestrator' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
