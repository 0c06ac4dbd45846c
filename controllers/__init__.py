"""Predictor feedbacks for switched linear systems with a long input delay (pure NumPy).

:class:`Controller` is the abstract base, :class:`ControllerProtocol` what the
co-simulation loop needs, :mod:`controllers.registry` the names (built-in and entry points
``swdelay.controllers``) and the one builder. Importing this package imports neither
cvxpy (:mod:`controllers.design` imports it when a convex averaging (8)-(9) is solved)
nor scipy: :mod:`controllers.design` and :mod:`controllers.theory` load on first use, so
that validating a scenario (``swdelay scenario list``) starts fast.
"""

import importlib

from controllers import registry  # noqa: F401
from controllers.base import Controller  # noqa: F401
from controllers.exact import ExactPredictor  # noqa: F401
from controllers.predictors import (  # noqa: F401
    AveragePredictor,
    AveragingPredictor,
    SingleModePredictor,
    StateFeedback,
)
from controllers.protocol import ControllerInputs, ControllerProtocol  # noqa: F401


def __getattr__(name: str):
    """``controllers.design`` and ``controllers.theory``, imported on first access."""
    if name in ("design", "theory"):
        return importlib.import_module(f"controllers.{name}")
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")
