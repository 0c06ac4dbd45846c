"""The FMI 3.0 controller FMU (same model.c on the FMI 3 glue): valid, and the same u as the
FMI 2.0 FMU for the same inputs, bit for bit, including the undo of a tentative sample."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from support.systems import paper_system, random_system

from fmus.controller.fmu import controller_fmu
from orchestrator.fmu_controller import FMUController


@pytest.mark.parametrize("kind", ["U1", "U2", "exact"])
def test_fmi3_validates(kind):
    from fmpy.validation import validate_fmu

    system = paper_system()
    path = controller_fmu(system.python(kind).describe(), system.u_history, fmi_version=3)
    assert validate_fmu(str(path)) == []
    proc = subprocess.run(["fmutool", "-input", str(path), "-check"], capture_output=True,
                          text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "No semantic error" in out, out


def test_fmi3_equals_fmi2_step_by_step(tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    system = random_system()
    d = system.python("U2").describe()
    path3 = controller_fmu(d, system.u_history, fmi_version=3)
    md = read_model_description(str(path3))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path3), str(tmp_path / "u3")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c3")
    fmu.instantiate()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    ref = FMUController(controller_fmu(d, system.u_history))
    ref.reset(0.0)
    rng = np.random.default_rng(11)
    h = system.h
    for k in range(80):
        x, sigma = rng.normal(size=3), int(rng.integers(1, 5))
        fmu.setFloat64([vr["x"]], list(x + 1.0))          # a wrong value first (undone)
        fmu.setInt32([vr["sigma"]], [sigma])
        fmu.getFloat64([vr["u"]], nValues=2)
        fmu.setFloat64([vr["x"]], list(x))
        u3 = fmu.getFloat64([vr["u"]], nValues=2)
        fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        np.testing.assert_array_equal(u3, ref(k * h, x, sigma))
    fmu.terminate()
    fmu.freeInstance()
    ref.close()
