"""Fixtures of the SSP tests: a private cache for every FMU they build."""

from support.cache import private_cache  # noqa: F401
