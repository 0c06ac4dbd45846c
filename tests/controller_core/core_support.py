"""Fixtures and helpers of the controller-core tests, on the shared systems of
:mod:`support.systems` (the paper's example and the random n = 3, m = 2, p = 4 system).

Every library and FMU is built into a per-session cache, never the user's
(:mod:`support.cache`).
"""

from __future__ import annotations

import pytest
from support.systems import SYSTEMS, System, use_plant_expm

from fmus.controller import CompiledController


@pytest.fixture(scope="session", params=sorted(SYSTEMS))
def system(request) -> System:
    return SYSTEMS[request.param]()


def twin(controller, **options) -> CompiledController:
    """The compiled controller with the parameters of a Python controller."""
    return CompiledController.like(controller.describe(), **options)


@pytest.fixture
def plant_expm(monkeypatch):
    """Make the Python controllers build their tables from the core's (the plant's) expm
    (see :func:`support.systems.use_plant_expm`)."""
    use_plant_expm(monkeypatch)
