"""FMU log messages stay safe after a CoSimulation is gone.

fmpy's native logger proxy keeps one process-wide pointer to the last Python logger it was
given; a CoSimulation must not leave it dangling (regression: a container FMU that logged
after an earlier CoSimulation had been collected crashed the process).
"""

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = textwrap.dedent("""
    import gc, logging
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    from fmus import PlantSpec, plant_fmu
    from orchestrator import CoSimulation, Scenario, simulate

    logging.basicConfig(level=logging.ERROR)
    paper = Scenario.load("paper")
    with CoSimulation(plant_fmu(paper.plant_spec())) as sim:
        simulate(paper, {"simulation.T": 0.05}, cosim=sim)
    del sim
    gc.collect()
    path = plant_fmu(paper.plant_spec())
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="other")
    fmu.instantiate()                      # fmpy's default callbacks (through the proxy)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    try:
        fmu.doStep(0.0, float("nan"))      # the FMU logs an error through the proxy
    except FMICallException:
        print("logged and refused")
    fmu.freeInstance()
""")


def test_logging_after_a_collected_cosimulation_does_not_crash():
    done = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert "logged and refused" in done.stdout
    assert "step" in done.stderr.lower()   # the FMU's message reached logging
