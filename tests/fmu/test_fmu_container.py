"""The plant inside a container FMU made by a third-party tool (fmu-manipulation-toolbox)
gives the same outputs as the plant stepped directly."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmus import PlantSpec

assembly = pytest.importorskip("fmu_manipulation_toolbox.assembly")


def simulate(path, h, K, unzipdir):
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(unzipdir)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    outs = [vr[n] for n in ("x[1]", "x[2]", "u_delayed[1]")]
    rows = []
    for k in range(K):
        rows.append(fmu.getReal(outs))
        fmu.setReal([vr["u[1]"]], [np.sin(0.3 * k) + (k >= 5)])
        fmu.setInteger([vr["sigma"]], [k // 15 % 3 + 1])
        fmu.doStep(k * h, h)
    rows.append(fmu.getReal(outs))
    fmu.terminate()
    fmu.freeInstance()
    return np.array(rows)


@pytest.mark.slow
def test_container_fmu_same_outputs_as_direct(build, tmp_path):
    rng = np.random.default_rng(1)
    A = rng.standard_normal((3, 2, 2)) - 1.5 * np.eye(2)
    spec = PlantSpec(A=A, B=rng.standard_normal((3, 2, 1)), D=0.035, x0=[1.0, -1.0],
                     u_history=[0.25])
    plant = build(2, 1, 3, spec=spec, name="plant_for_container.fmu")
    shutil.copy(plant.path, tmp_path / "plant.fmu")
    h = 0.01
    node = assembly.AssemblyNode("container.fmu", step_size=h, auto_input=True,
                                 auto_output=True)
    node.add_fmu("plant.fmu")
    node.make_fmu(tmp_path)
    container = tmp_path / "container.fmu"
    md = read_model_description(str(container))
    assert md.coSimulation.modelIdentifier != "swdelay_plant"   # really a different FMU
    direct = simulate(plant.path, h, 120, tmp_path / "direct")
    wrapped = simulate(container, h, 120, tmp_path / "wrapped")
    assert np.max(np.abs(direct[:, 2])) > 0.5                  # the delayed input moved
    np.testing.assert_array_equal(wrapped, direct)
