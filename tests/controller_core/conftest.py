"""Fixtures of the controller-core tests; the helpers live in ``core_support`` (a module name
of its own, so no other folder's conftest can shadow it when the suite runs together)."""

from core_support import plant_expm, system  # noqa: F401
from support.cache import private_cache  # noqa: F401
