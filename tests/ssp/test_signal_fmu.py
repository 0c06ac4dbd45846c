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


def test_valid_and_equal_to_the_signal_on_the_grid(paper_signal, tmp_path):
    from fmpy.validation import validate_fmu

    path = signal_fmu(paper_signal.instants, paper_signal.modes, 3)
    assert validate_fmu(str(path)) == []
    proc = subprocess.run(["fmutool", "-input", str(path), "-check"], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0 and "No semantic error" in proc.stdout + proc.stderr
    fmu, vr, _ = _open(path, tmp_path, "swdelay-signal-grid")
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    sigma = [fmu.getInteger([vr["sigma"]])[0]]
    for k in range(10000):
        fmu.doStep(k * 1e-3, 1e-3)
        sigma.append(fmu.getInteger([vr["sigma"]])[0])
    fmu.terminate()
    fmu.freeInstance()
    t = np.arange(10001) * 1e-3
    np.testing.assert_array_equal(sigma, paper_signal.mode_at(t))


@pytest.mark.parametrize("instants,modes,error,message", [
    ([0.0, 1.0], [1], DimensionError, "2 instants and 1 modes"),
    ([0.0, 1.0, 1.0], [1, 2, 1], ConfigurationError, "strictly ascending"),
    ([0.0, 1.0], [1, 4], ConfigurationError, r"modes: expected integers in 1..3"),
])
def test_bad_table_refused_by_the_builder(instants, modes, error, message):
    with pytest.raises(error, match=message):
        signal_fmu(instants, modes, 3)


class _Log:
    """Collects an instance's FMU messages through the orchestrator's shared callbacks
    (a per-test fmpy logger would leave fmpy's process-wide logger proxy dangling)."""

    def __init__(self):
        self.lines = []

    def _log(self, status, category, text):
        self.lines.append(text)


def _open(path, tmp_path, name):
    """An FMU2Slave on the orchestrator's shared callbacks, its references and its log."""
    import weakref

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from orchestrator.cosim import _LOG_ROUTES, _shared_callbacks

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    log = _Log()
    _LOG_ROUTES[name.encode()] = weakref.ref(log)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / name)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(callbacks=_shared_callbacks())
    return fmu, vr, log


def test_bad_table_refused_by_the_fmu_with_a_logged_error(paper_signal, tmp_path):
    from fmpy.fmi1 import FMICallException

    path = signal_fmu(paper_signal.instants, paper_signal.modes, 3)
    fmu, vr, log = _open(path, tmp_path, "swdelay-signal-bad")
    fmu.setReal([vr["instants[3]"]], [1.0])
    fmu.setInteger([vr["modes[2]"]], [5])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    fmu.freeInstance()
    text = "\n".join(log.lines)
    assert "instants[3] = 1 is not after instants[2] = 1.826" in text, text
    assert "modes[2] = 5 must be in 1..3" in text, text
