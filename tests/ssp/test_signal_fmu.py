"""The switching-signal source FMU: valid, sigma(t) equal to SwitchingSignal.mode_at on
the grid, and a bad table refused (by the builder, and by the FMU at initialization with a
logged Error)."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from fmus.signal import signal_fmu
from orchestrator import Scenario
from swdelay.errors import ConfigurationError, DimensionError


@pytest.fixture(scope="module")
def paper_signal():
    return Scenario.load("paper").signal()


def test_valid_and_equal_to_the_signal_on_the_grid(paper_signal):
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    path = signal_fmu(paper_signal.instants, paper_signal.modes, 3)
    assert validate_fmu(str(path)) == []
    proc = subprocess.run(["fmutool", "-input", str(path), "-check"], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0 and "No semantic error" in proc.stdout + proc.stderr
    out = simulate_fmu(str(path), step_size=1e-3, stop_time=10.0, output_interval=1e-3)
    assert len(out) == 10001
    np.testing.assert_array_equal(out["sigma"], paper_signal.mode_at(out["time"]))


@pytest.mark.parametrize("instants,modes,error,message", [
    ([0.0, 1.0], [1], DimensionError, "2 instants and 1 modes"),
    ([0.0, 1.0, 1.0], [1, 2, 1], ConfigurationError, "strictly ascending"),
    ([0.0, 1.0], [1, 4], ConfigurationError, r"modes: expected integers in 1..3"),
])
def test_bad_table_refused_by_the_builder(instants, modes, error, message):
    with pytest.raises(error, match=message):
        signal_fmu(instants, modes, 3)


def test_bad_table_refused_by_the_fmu_with_a_logged_error(paper_signal):
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException

    path = signal_fmu(paper_signal.instants, paper_signal.modes, 3)
    messages = []

    def logger(component, instance, status, category, message):
        messages.append(message.decode())

    with pytest.raises(FMICallException):
        simulate_fmu(str(path), stop_time=1.0, step_size=1e-3, logger=logger,
                     start_values={"instants[3]": 1.0, "modes[2]": 5})
    text = "\n".join(messages)
    assert "instants[3] = 1 is not after instants[2] = 1.826" in text, text
    assert "modes[2] = 5 must be in 1..3" in text, text
