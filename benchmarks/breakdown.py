"""Where a co-simulation step goes: its parts timed one by one (a profiling aid).

Usage: ``python benchmarks/breakdown.py [N_STATES P D_OVER_H]`` (default 2 3 1000).

For each controller it prints the per-step cost of

- ``fmi``: the loop's FMI traffic alone (get x, get u_delayed, set sigma, set u, doStep)
  through fmpy's raw ctypes functions, with a constant u;
- ``call``: ``controller(t, x, sigma)``, the public call;
- ``prediction``: reading ``controller.prediction`` after each call (lazy for U1/U2);
- ``cosim``: the full step of ``CoSimulation.run`` (as in ``run.py``).

The parts are timed in separate loops, so they need not add up to the full step exactly;
the difference is the loop's own bookkeeping (recording, checks, Python overhead).
"""

from __future__ import annotations

import ctypes
import os
import sys
import tempfile
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from benchmarks.loop import build_fmu, time_cosim  # noqa: E402
from benchmarks.measure import CONTROLLERS, make_controller  # noqa: E402
from benchmarks.systems import Case, grid_modes, random_signal, random_system  # noqa: E402
from benchmarks.timing import Budget, per_step  # noqa: E402

BUDGET = Budget(seconds=0.2, repeats=5, max_steps=20000)
CAPACITY = 16 + int((BUDGET.repeats + 1.5) * BUDGET.max_steps)


def fmi_stepper(case: Case, system):
    """``run(count)``: the five FMI calls of one loop step, raw ctypes, no controller."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = build_fmu(case, system)
    md = read_model_description(str(path))
    unzipdir = extract(str(path), unzipdir=tempfile.mkdtemp(prefix="swdelay-breakdown-"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    raw = fmu._functions
    get, set_r, set_i, step = (raw[n] for n in ("fmi2GetReal", "fmi2SetReal", "fmi2SetInteger",
                                                "fmi2DoStep"))
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    x_vr = (ctypes.c_uint * case.n)(*(by_name[f"x[{i + 1}]"] for i in range(case.n)))
    ud_vr = (ctypes.c_uint * case.m)(*(by_name[f"u_delayed[{i + 1}]"] for i in range(case.m)))
    u_vr = (ctypes.c_uint * case.m)(*(by_name[f"u[{i + 1}]"] for i in range(case.m)))
    s_vr = (ctypes.c_uint * 1)(by_name["sigma"])
    xs, uds = (ctypes.c_double * case.n)(), (ctypes.c_double * case.m)()
    us, ss = (ctypes.c_double * case.m)(*([0.1] * case.m)), (ctypes.c_int * 1)(1)
    comp, h, state = fmu.component, case.h, {"k": 0}

    def run(count: int) -> None:
        k = state["k"]
        for j in range(k, k + count):
            get(comp, x_vr, case.n, xs)
            get(comp, ud_vr, case.m, uds)
            set_i(comp, s_vr, 1, ss)
            set_r(comp, u_vr, case.m, us)
            step(comp, j * h, h, 1)
        state["k"] = k + count

    return run


def law_stepper(ctrl, case: Case, signal, *, prediction: bool):
    """``run(count)`` calls of the controller, reading its prediction when asked."""
    modes = [int(s) for s in grid_modes(signal, case.h, CAPACITY)]
    states = list(np.random.default_rng(2).standard_normal((1024, case.n)))
    ctrl.reset(0.0)
    state, h = {"k": 0}, case.h

    def run(count: int) -> None:
        k = state["k"]
        for j in range(k, k + count):
            ctrl(j * h, states[j % 1024], modes[j])
            if prediction:
                ctrl.prediction  # noqa: B018 - the property computes it
        state["k"] = k + count

    return run


def breakdown(case: Case) -> dict:
    """Seconds per step of each part, per controller (see the module docstring)."""
    system = random_system(case)
    signal = random_signal(case, (CAPACITY + case.N + 4) * case.h)
    out = {"fmi": per_step(fmi_stepper(case, system), BUDGET)}
    for name in CONTROLLERS:
        parts = {}
        for label, pred in (("call", False), ("prediction", True)):
            ctrl = make_controller(name, case, system, signal)
            parts[label] = per_step(law_stepper(ctrl, case, signal, prediction=pred), BUDGET)
        parts["prediction"] -= parts["call"]
        parts["cosim"] = time_cosim(name, case, BUDGET)[0]
        out[name] = parts
    return out


def main(argv: list[str]) -> int:
    """Print the breakdown table in microseconds per step."""
    n, p, N = (int(a) for a in argv[:3]) if len(argv) >= 3 else (2, 3, 1000)
    case = Case(n, max(1, n // 10), p, N)
    result = breakdown(case)
    print(f"{case.label}: FMI traffic alone {result['fmi'] * 1e6:.2f} us/step")
    print("| controller | call | + prediction | co-sim step |")
    print("|---|---|---|---|")
    for name in CONTROLLERS:
        r = {k: v * 1e6 for k, v in result[name].items()}
        print(f"| {name} | {r['call']:.2f} | {r['prediction']:.2f} | {r['cosim']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
