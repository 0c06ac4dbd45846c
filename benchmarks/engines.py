"""The candidate engines of the compiled closed loop, measured on the same loop in one run.

The paper's loop (U1 by default, h = 1e-3, 10 000 steps) stepped by

- ``ours``: swdelay's compiled engine (``engine="compiled"``: the plant FMU's own FMI
  functions and the controller core, called from one C loop per run);
- ``libcosim``: the Open Simulation Platform's engine (libcosimpy) running the SSP that
  ``swdelay export-ssp`` writes (:func:`orchestrator.ssp.export_ssp`: plant FMU +
  controller FMU + signal FMU, fixed-step Jacobi, the plant's D - h);
- ``fmucontainer``: a container FMU made by fmu-manipulation-toolbox from the same three
  FMUs with internal links and the start values, stepped by fmpy with a coarse
  communication interval (0.1 s: 100 internal steps of h per ``fmi2DoStep``).  Its
  schedule is *sequential* in the order controller, plant, signal with the plant's own D
  (a Gauss-Seidel step: the plant gets u_k in the step where the controller computed it,
  and the plant and the controller get sigma(t_k), the signal's output from the step
  before).  Its parallel (Jacobi) schedule with D - h, like libcosim's, is *not* the loop:
  its initialization propagates the links at t0 (in every configuration order tried), so
  the controller has x(t0) set before its output is read and shows u_0 (its documented
  tentative sample, fmus/controller/model.c), not u_history; the plant then holds u_0 on
  [D - h, D) as well as on [D, D + h), x(D) is off by Gamma_1(h) u_0, and the predictor
  amplifies that to ~10 % (``--container-schedule jacobi`` reproduces it).

Each is timed on its stepping alone (set-up, instantiation and initialization excluded:
the marginal cost per step, ``(steps of 10 s - steps of 2 s) / 8000``, min over repeats)
and checked against our run: the printed error is max |x - x_ours| over t = 1, 2, ..., 10
relative to max |x_ours| (libcosim and the sequential container agree to about 1e-12;
see benchmarks/README.md, "Why this candidate").  Prints, never asserts.

Usage::

    OPENBLAS_NUM_THREADS=1 python3 benchmarks/engines.py [--law U1] [--repeats 5]
        [--container-schedule gauss-seidel|jacobi]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SHORT, LONG = 2.0, 10.0          # horizons whose difference is timed
CHECK_TIMES = tuple(float(t) for t in range(1, 11))
INTERVAL = 0.1                   # the container's communication interval
PLANT, CONTROLLER, SIGNAL = "plant.fmu", "controller.fmu", "signal.fmu"
#: fmucontainer schedules: (sequential flag, configuration order, the plant's delay)
SCHEDULES = {"gauss-seidel": (True, (CONTROLLER, PLANT, SIGNAL), "D"),
             "jacobi": (False, (PLANT, CONTROLLER, SIGNAL), "D - h")}


def ours(scenario, law: str, repeats: int):
    """(seconds per step, x at CHECK_TIMES) of the compiled engine."""
    from fmus import plant_fmu
    from orchestrator.cosim import CoSimulation

    spec, h = scenario.plant_spec(), scenario.simulation.h
    signal = scenario.signal()
    ctrl = scenario.controller(law, signal=signal)
    from orchestrator.engine import compiled_twin

    twin = compiled_twin(ctrl)
    walls = {SHORT: [], LONG: []}
    with CoSimulation(plant_fmu(spec)) as sim:
        for _ in range(repeats):
            for T in (SHORT, LONG):
                res = sim.run(twin, signal, h, T, start_values=dict(spec.start_values()),
                              engine="compiled", record_prediction=False)
                walls[T].append(res.attrs["wall_time_s"])
    assert res.status == "ok", res.message
    per_step = (min(walls[LONG]) - min(walls[SHORT])) / round((LONG - SHORT) / h)
    rows = [round(t / h) for t in CHECK_TIMES]
    return per_step, res.x[rows]


def _extract(ssp: Path, folder: Path) -> Path:
    with zipfile.ZipFile(ssp) as zf:
        zf.extractall(folder)
    return folder


def libcosim(ssp: Path, h: float, repeats: int, tmp: Path):
    """(seconds per step, x at CHECK_TIMES) of libcosim running the SSP."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)

    folder = _extract(ssp, tmp / "libcosim")
    short, long_ = round(SHORT / h), round(LONG / h)
    best = np.inf
    for _ in range(repeats):
        execution = CosimExecution.from_ssp_file(str(folder))
        assert execution.step(short)
        middle = time.perf_counter()
        assert execution.step(long_ - short)
        best = min(best, (time.perf_counter() - middle) / (long_ - short))
        del execution
    # the check run: x after each whole second (libcosim's step k shows x(t_{k+1}))
    execution = CosimExecution.from_ssp_file(str(folder))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index["plant"])}
    x_refs = sorted((r for name, r in refs.items() if name.startswith("x[")),
                    key=lambda r: r)
    xs, done = [], 0
    for t in CHECK_TIMES:
        target = round(t / h)
        assert execution.step(target - done)
        done = target
        xs.append(observer.last_real_values(index["plant"], x_refs))
    return best, np.array(xs)


def container_description(values: dict, n: int, m: int, h: float,
                          schedule: str = "gauss-seidel") -> dict:
    """The fmucontainer JSON of the loop: the SSP's links, start values, x as outputs.

    ``values`` holds the start values by FMU file name, the plant's D already the one
    ``schedule`` needs (:data:`SCHEDULES`).  In the sequential mode the container steps its
    FMUs one after the other in the order of ``"fmu"``, each with the outputs just read
    from the ones before it (fmu_manipulation_toolbox/container/builder.py,
    ``check_sequential_order``): controller first (u_k from x(t_k), sigma(t_k)), then the
    plant (u_k at once: the plant's D itself), then the signal, whose output after the
    step is sigma(t_{k+1}), read by the other two at the next step (the builder warns that
    these two links go against the order; that is the point).
    """
    sequential, order, _ = SCHEDULES[schedule]
    links = [[PLANT, f"x[{i}]", CONTROLLER, f"x[{i}]"] for i in range(1, n + 1)]
    links += [[CONTROLLER, f"u[{j}]", PLANT, f"u[{j}]"] for j in range(1, m + 1)]
    links += [[SIGNAL, "sigma", PLANT, "sigma"], [SIGNAL, "sigma", CONTROLLER, "sigma"]]
    start = [[fmu, name, str(value)] for fmu, group in values.items()
             for name, value in group.items()]
    return {"name": "loop.fmu", "step_size": h, "auto_link": False, "auto_input": False,
            "auto_output": False, "auto_parameter": False, "sequential": sequential,
            "fmu": list(order), "link": links, "start": start,
            "output": [[PLANT, f"x[{i}]", f"x{i}"] for i in range(1, n + 1)]}


def container_values(scenario, law, schedule: str) -> dict:
    """The start values by FMU file name; the plant's D as ``schedule`` needs it."""
    from fmus.controller.fmu import start_values
    from orchestrator.ssp import jacobi_plant_values

    spec, h = scenario.plant_spec(), scenario.simulation.h
    plant = (dict(spec.start_values()) if SCHEDULES[schedule][2] == "D"
             else jacobi_plant_values(spec, h))
    return {PLANT: plant, CONTROLLER: start_values(law.describe(), spec.u_history)}


def build_container(ssp: Path, values: dict, n: int, m: int, h: float, tmp: Path,
                    schedule: str = "gauss-seidel") -> Path:
    """``fmucontainer -container loop.json`` on the SSP's three FMUs; returns loop.fmu.

    Raises RuntimeError with fmucontainer's own last lines when it fails.
    """
    import subprocess

    folder = tmp / "container"
    folder.mkdir()
    with zipfile.ZipFile(ssp) as zf:
        for name in ("plant", "controller", "signal"):
            (folder / f"{name}.fmu").write_bytes(zf.read(f"resources/{name}.fmu"))
    (folder / "loop.json").write_text(json.dumps(container_description(values, n, m, h,
                                                                       schedule)))
    exe = shutil.which("fmucontainer")
    cmd = ([exe] if exe else [sys.executable, "-m", "fmu_manipulation_toolbox.cli.fmucontainer"])
    proc = subprocess.run(cmd + ["-container", "loop.json", "-fmu-directory", str(folder)],
                          cwd=folder, capture_output=True, text=True)
    out = folder / "loop.fmu"
    if proc.returncode != 0 or not out.is_file():
        tail = (proc.stdout + proc.stderr).strip().splitlines()[-3:]
        raise RuntimeError("fmucontainer failed: " + " | ".join(tail))
    return out


def container(fmu: Path, h: float, n: int, repeats: int, tmp: Path):
    """(seconds per internal step, x at CHECK_TIMES) of the container stepped by fmpy."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    unzip = extract(str(fmu), unzipdir=str(tmp / "container-unzip"))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    x_vrs = [vrs[f"x{i}"] for i in range(1, n + 1)]
    best, xs = np.inf, []
    for r in range(repeats + 1):
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                          modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=f"loop{r}")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0, stopTime=LONG)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        marks = {}
        steps = round(LONG / INTERVAL)
        for k in range(steps):
            if k == round(SHORT / INTERVAL):
                marks["short"] = time.perf_counter()
            slave.doStep(currentCommunicationPoint=k * INTERVAL,
                         communicationStepSize=INTERVAL)
            t = (k + 1) * INTERVAL
            if r == repeats and any(abs(t - c) < 1e-9 for c in CHECK_TIMES):
                xs.append(slave.getReal(x_vrs))
        if r < repeats:
            best = min(best, (time.perf_counter() - marks["short"])
                       / round((LONG - SHORT) / h))
        slave.terminate()
        slave.freeInstance()
    return best, np.array(xs)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--law", default="U1", choices=("U1", "U2", "exact"))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--container-schedule", default="gauss-seidel", choices=SCHEDULES,
                        help="gauss-seidel: sequential, controller-plant-signal, D (the "
                             "loop); jacobi: parallel, D - h (differs ~10 %%, see the top)")
    args = parser.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from orchestrator import Scenario
    from orchestrator.ssp import export_ssp

    scenario = Scenario.load("paper")
    h, spec = scenario.simulation.h, scenario.plant_spec()
    n, m = spec.n_states, spec.n_inputs
    law = scenario.controller(args.law)
    schedule = args.container_schedule
    values = container_values(scenario, law, schedule)
    rows = []
    with tempfile.TemporaryDirectory(prefix="swdelay-engines-") as tmp:
        tmp = Path(tmp)
        ssp = export_ssp(scenario, tmp / "loop.ssp", controller=args.law)
        base, x_ref = ours(scenario, args.law, args.repeats)
        scale = float(np.max(np.abs(x_ref)))
        rows.append(("ours: compiled engine (one C loop per run)", base, 0.0))
        try:
            step, xs = libcosim(ssp, h, args.repeats, tmp)
            rows.append(("libcosim (libcosimpy) running loop.ssp", step,
                         float(np.max(np.abs(xs - x_ref))) / scale))
        except ImportError as exc:
            rows.append((f"libcosim: not measured ({exc})", None, None))
        try:
            fmu = build_container(ssp, values, n, m, h, tmp, schedule)
            step, xs = container(fmu, h, n, args.repeats, tmp)
            rows.append((f"fmucontainer ({schedule}), fmpy doStep every {INTERVAL:g} s", step,
                         float(np.max(np.abs(xs - x_ref))) / scale))
        except (RuntimeError, OSError, ImportError) as exc:
            rows.append((f"fmucontainer: not measured ({exc})", None, None))
    print(f"paper loop, {args.law}, h = {h:g}, per step of stepping alone "
          f"(min of {args.repeats}); load average {os.getloadavg()[0]:.1f}")
    print(f"{'engine':52s} {'us/step':>9s} {'x ours':>8s} {'max |dx|/max |x|':>17s}")
    for name, step, err in rows:
        if step is None:
            print(name)
            continue
        print(f"{name:52s} {step * 1e6:9.3f} {step / base:7.1f}x {err:17.1e}")


if __name__ == "__main__":
    main()
