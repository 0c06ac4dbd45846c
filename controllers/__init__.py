"""controllers."""

from controllers import design, theory  # noqa: F401
