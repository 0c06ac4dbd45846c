"""Fixtures for the plant FMU tests: built FMUs in a private cache and fmpy instances.

Every FMU here is built by ``fmus.build_plant_fmu`` into a per-session cache directory,
so the tests never touch the user's cache.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from plant_helpers import BuiltFMU, Plant
from support.cache import private_cache  # noqa: F401 (autouse: this folder's own cache)

from fmus import PlantSpec, build_plant_fmu


def _build(root: Path, n: int, m: int, p: int, spec: PlantSpec | None = None,
           name: str | None = None) -> BuiltFMU:
    path = build_plant_fmu(n, m, p, out=root / (name or f"plant_{n}x{m}x{p}.fmu"), spec=spec)
    unzipdir = extract(str(path), unzipdir=str(root / (path.stem + "_x")))
    return BuiltFMU(path, unzipdir, read_model_description(str(path)))


@pytest.fixture(scope="session")
def fmu_root(tmp_path_factory, private_cache):  # noqa: F811 (the fixture imported above)
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def fmu213(fmu_root) -> BuiltFMU:
    """n = 2 states, m = 1 input, p = 3 modes, default spec."""
    return _build(fmu_root, 2, 1, 3)


@pytest.fixture(scope="session")
def fmu322(fmu_root) -> BuiltFMU:
    """n = 3 states, m = 2 inputs, p = 2 modes, default spec."""
    return _build(fmu_root, 3, 2, 2)


@pytest.fixture(scope="session")
def build(fmu_root):
    """Factory: build_plant_fmu(n, m, p, spec) into the session directory."""
    def make(n, m, p, spec=None, name=None):
        return _build(fmu_root, n, m, p, spec, name)
    return make


@pytest.fixture
def plant(fmu213):
    """A fresh 2x1x3 instance, freed after the test."""
    p = Plant(fmu213)
    yield p
    p.free()


@pytest.fixture
def make_plant():
    """Factory of Plant instances that are all freed after the test."""
    made: list[Plant] = []

    def make(fmu: BuiltFMU, **kwargs) -> Plant:
        p = Plant(fmu, **kwargs)
        made.append(p)
        return p

    yield make
    for p in made:
        p.free()
