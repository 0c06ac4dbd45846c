"""The plant FMU: C sources (package data) and the Python that builds and checks .fmu files.

Public API: :class:`PlantSpec`, :func:`build_plant_fmu`, :func:`plant_fmu` (cached FMU for a
spec) and :func:`validate_plant_fmu`.
"""

from fmus.build import build_plant_fmu, plant_fmu
from fmus.spec import PlantSpec
from fmus.validate import validate_plant_fmu

__all__ = ["PlantSpec", "build_plant_fmu", "plant_fmu", "validate_plant_fmu"]
