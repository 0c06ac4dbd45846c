"""controllers."""

from controllers import design, theory  # noqa: F401
from controllers.base import Controller  # noqa: F401
from controllers.predictors import (  # noqa: F401
    AveragePredictor,
    AveragingPredictor,
    ExactPredictor,
    SingleModePredictor,
    StateFeedback,
)
