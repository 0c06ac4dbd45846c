"""Predictor feedbacks for switched linear systems with a long input delay (pure NumPy).

:class:`Controller` is the abstract base, :class:`ControllerProtocol` what the
co-simulation loop needs, :mod:`controllers.registry` the names (built-in and entry points
``swdelay.controllers``) and the one builder. Importing this package does not import
cvxpy: :mod:`controllers.design` imports it when a convex averaging (8)-(9) is solved.
"""

from controllers import design, registry, theory  # noqa: F401
from controllers.base import Controller  # noqa: F401
from controllers.exact import ExactPredictor  # noqa: F401
from controllers.predictors import (  # noqa: F401
    AveragePredictor,
    AveragingPredictor,
    SingleModePredictor,
    StateFeedback,
)
from controllers.protocol import ControllerInputs, ControllerProtocol  # noqa: F401
