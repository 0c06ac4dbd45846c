"""scenario.py's parts: each name callers import from orchestrator.scenario is the one
object defined in its own module, and each module stays about one topic in size."""

from pathlib import Path

import pytest

import orchestrator.overrides as overrides
import orchestrator.scenario as scenario
import orchestrator.scenario_schema as schema
import orchestrator.scenario_sections as sections
from swdelay.errors import ConfigurationError

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(("name", "home"), [
    ("SCHEMA", schema), ("AVERAGES", schema), ("INTEGRATORS", schema),
    ("apply_overrides", overrides), ("parse_override", overrides),
    ("PlantConfig", sections), ("DesignConfig", sections), ("ControllerConfig", sections),
    ("SignalConfig", sections), ("SimulationConfig", sections), ("Mode", sections),
    ("LqrConfig", sections),
])
def test_names_imported_from_scenario_are_those_of_their_module(name, home):
    assert getattr(scenario, name) is getattr(home, name)
    assert name in scenario.__all__


def test_an_override_error_reads_as_before():
    with pytest.raises(ConfigurationError, match=r"--set plant\.DD: unknown key "
                                                 r"'plant\.DD' \(did you mean 'plant\.D'\?\)"):
        overrides.parse_override("plant.DD=1")


def test_every_scenario_module_is_under_600_lines():
    for name in ("scenario", "scenario_schema", "scenario_sections", "overrides"):
        lines = (ROOT / "orchestrator" / f"{name}.py").read_text().count("\n")
        assert lines < 600, name
