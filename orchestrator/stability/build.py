"""Controller laws of a scenario at any step h, through the controllers' public constructors."""

from __future__ import annotations

import numpy as np

from orchestrator.stability.laws import law_of
from swdelay.errors import ConfigurationError

__all__ = ["LAWS", "scenario_law", "scenario_controller", "scenario_matrices"]

#: The control laws the stability analysis covers.
LAWS = ("U1", "U2", "exact")


class _OneMode:
    """The trivial signal (mode 1 from t = 0) the exact predictor's constructor needs."""

    instants = np.array([0.0])
    modes = np.array([1])


def scenario_matrices(scenario) -> dict:
    """A, B, K, (A_bar, B_bar, K_bar) and D_c of a scenario."""
    K = scenario.gains()
    A_bar, B_bar, K_bar = scenario.averages(K)
    return {"A": scenario.plant.A, "B": scenario.plant.B, "K": K, "A_bar": A_bar,
            "B_bar": B_bar, "K_bar": K_bar, "D_c": scenario.controller_delay}


def scenario_law(scenario, kind: str, h: float, *, tau_d: float | None = None,
                 history: str = "own", true_delay: float | None = None, mats=None):
    """The :mod:`~orchestrator.stability.laws` law of controller ``kind`` at step h.

    U1 and U2 use dwell-time knowledge with ``tau_d`` (default the scenario's
    ``signal.tau_d``); the exact discretisation always.
    """
    return law_of(scenario_controller(scenario, kind, h, tau_d=tau_d, history=history,
                                      true_delay=true_delay, mats=mats))


def scenario_controller(scenario, kind: str, h: float, *, tau_d: float | None = None,
                        history: str = "own", true_delay: float | None = None, mats=None,
                        signal=None):
    """The controller ``kind`` of a scenario at step h (exact discretisation).

    ``signal`` is what the exact predictor looks ahead in (default: mode 1 for ever).
    """
    import controllers as predictors

    if kind not in LAWS:
        raise ConfigurationError(f"controller {kind!r}: expected one of {', '.join(LAWS)}")
    m = mats or scenario_matrices(scenario)
    common = {"delay": m["D_c"], "h": h, "discretization": "exact", "history": history,
              "true_delay": true_delay}
    if kind == "exact":
        ctrl = predictors.ExactPredictor(m["A"], m["B"], m["K"], signal=signal or _OneMode(),
                                         **common)
    else:
        td = scenario.signal_config.tau_d if tau_d is None else tau_d
        if td is None:
            raise ConfigurationError("signal.tau_d: required by the U1/U2 analysis")
        if kind == "U1":
            ctrl = predictors.AveragePredictor(m["A"], m["B"], m["A_bar"], m["B_bar"],
                                               m["K_bar"], tau_d=td, **common)
        else:
            ctrl = predictors.AveragingPredictor(m["A"], m["B"], m["K"], tau_d=td, **common)
    return ctrl
