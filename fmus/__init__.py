"""The plant FMU: C sources (package data) and the Python that builds and checks .fmu files.

``fmus/common`` holds the generic FMI 2.0 / 3.0 glue, runtime and linear algebra (no model
knowledge), ``fmus/plant`` the plant's model.c.  Public API: :class:`PlantSpec`,
:func:`build_plant_fmu`, :func:`plant_fmu` (the cached FMU for a spec's size; its values
are set at run time) and :func:`validate_plant_fmu`.
"""

from fmus.build import build_plant_fmu, plant_fmu
from fmus.spec import PlantSpec
from fmus.validate import validate_plant_fmu

__all__ = ["PlantSpec", "build_plant_fmu", "plant_fmu", "validate_plant_fmu"]
