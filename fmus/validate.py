"""Check a plant FMU (FMI 2.0 or 3.0): fmpy's static validation plus this FMU's contract.

:func:`validate_plant_fmu` returns a list of problems (empty when the FMU is fine):

1. ``fmpy.validation.validate_fmu`` (XML schema, names, ModelStructure, start values);
2. the variables of the plant with the right type, causality, variability and value
   reference (FMI 3: and dimensions), the capability flags, a Linux binary;
3. a short co-simulation through fmpy with a fixed test system (D not a multiple of h,
   mode switches, variable steps) compared with an independent scipy.linalg.expm
   integration, and the timing contract (a step set at t_k appears in ``u_delayed``
   exactly at t_k + D).
"""

from __future__ import annotations

import re
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from fmus.build import model_identifier
from fmus.description import variables
from fmus.spec import INTEGRATORS, PlantSpec
from fmus.variables import plant_variables
from swdelay.linalg import zoh

REQUIRED_FLAGS = {"canHandleVariableCommunicationStepSize": True, "canGetAndSetFMUstate": True,
                  "canSerializeFMUstate": True, "canInterpolateInputs": False,
                  "canNotUseMemoryManagementFunctions": False}
EXACT_RTOL = 1e-10


def _dimensions(md) -> tuple[int, int, int] | None:
    if md.fmiVersion.startswith("3."):
        dims = {v.name: [int(d.start) for d in v.dimensions] for v in md.modelVariables}
        if len(dims.get("A", ())) != 3 or len(dims.get("u", ())) != 1:
            return None
        return dims["A"][1], dims["u"][0], dims["A"][0]
    names = [v.name for v in md.modelVariables]
    n = sum(bool(re.fullmatch(r"x\[\d+\]", s)) for s in names)
    m = sum(bool(re.fullmatch(r"u\[\d+\]", s)) for s in names)
    p = len({s.split(",")[0] for s in names if re.fullmatch(r"A\[\d+,\d+,\d+\]", s)})
    return (n, m, p) if n and m and p else None


def _check_variables_fmi3(md, dims) -> list[str]:
    problems = []
    actual = {v.name: v for v in md.modelVariables}
    for e in plant_variables(*dims):
        v = actual.get(e.name)
        if v is None:
            problems.append(f"variable {e.name} is missing")
            continue
        got = (v.type, v.causality, v.variability, v.valueReference,
               tuple(int(d.start) for d in v.dimensions))
        want = (e.type, e.causality, e.variability, e.vr3, e.dims)
        if got != want:
            problems.append(f"variable {e.name}: (type, causality, variability, "
                            f"valueReference, dimensions) = {got}; expected {want}")
    extra = sorted(set(actual) - {e.name for e in plant_variables(*dims)} - {"time"})
    if extra:
        problems.append(f"unexpected variables: {', '.join(extra[:5])}")
    return problems


def _check_variables(md, dims) -> list[str]:
    if md.fmiVersion.startswith("3."):
        return _check_variables_fmi3(md, dims)
    problems = []
    expected = variables(PlantSpec.default(*dims))
    actual = {v.name: v for v in md.modelVariables}
    for e in expected:
        v = actual.get(e["name"])
        if v is None:
            problems.append(f"variable {e['name']} is missing")
            continue
        got = (v.type, v.causality, v.variability, v.valueReference)
        want = (e["type"], e["causality"], e["variability"], e["vr"])
        if got != want:
            problems.append(f"variable {e['name']}: (type, causality, variability, "
                            f"valueReference) = {got}; expected {want}")
    extra = sorted(set(actual) - {e["name"] for e in expected})
    if extra:
        problems.append(f"unexpected variables: {', '.join(extra[:5])}")
    return problems


def _check_flags(md, dims) -> list[str]:
    cs = md.coSimulation
    if cs is None:
        return ["no CoSimulation element"]
    problems = []
    if cs.modelIdentifier != model_identifier(*dims):
        problems.append(f"modelIdentifier is {cs.modelIdentifier!r}; expected "
                        f"{model_identifier(*dims)!r}")
    for flag, want in REQUIRED_FLAGS.items():      # fmpy's names, for FMI 2 and FMI 3
        if bool(getattr(cs, flag)) != want:
            problems.append(f"CoSimulation {flag} = {getattr(cs, flag)}; expected {want}")
    return problems


def _test_system(n: int, m: int, p: int) -> PlantSpec:
    rng = np.random.default_rng(20240601)
    A = 0.6 * rng.standard_normal((p, n, n)) - 0.3 * np.eye(n)
    B = rng.standard_normal((p, n, m))
    return PlantSpec(A=A, B=B, D=0.25, x0=rng.standard_normal(n),
                     u_history=rng.standard_normal(m))


def _reference(spec: PlantSpec, times, us, sigmas) -> np.ndarray:
    """x at each communication point by exact integration, piece by piece, with scipy."""
    applied = [(times[0], spec.u_history)] + [(t + spec.D, u) for t, u in zip(times, us)]
    x, out = spec.x0.copy(), [spec.x0.copy()]
    for k in range(len(times) - 1):
        t0, t1, i = times[k], times[k + 1], sigmas[k] - 1
        cuts = sorted({t0, t1, *(a for a, _ in applied if t0 < a < t1)})
        for a, b in zip(cuts[:-1], cuts[1:]):
            v = [u for s, u in applied if s <= a][-1]
            Phi, Gam = zoh(spec.A[i], spec.B[i], b - a)
            x = Phi @ x + Gam @ v
        out.append(x.copy())
    return np.array(out)


def _simulate(path: Path, unzipdir: str, md, spec: PlantSpec, times, us, sigmas):
    if md.fmiVersion.startswith("3."):
        return _simulate_fmi3(unzipdir, md, spec, times, us, sigmas)
    from fmpy.fmi2 import FMU2Slave

    vr = {v.name: v.valueReference for v in md.modelVariables}
    n, m = spec.n_states, spec.n_inputs
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="validate")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=times[0])
        fmu.enterInitializationMode()
        start = spec.start_values()
        reals = {k: v for k, v in start.items() if isinstance(v, float)}
        ints = {k: v for k, v in start.items() if isinstance(v, int)}
        fmu.setReal([vr[k] for k in reals], list(reals.values()))
        fmu.setInteger([vr[k] for k in ints], list(ints.values()))
        fmu.exitInitializationMode()
        xs, uds = [], []
        x_vr = [vr[f"x[{r}]"] for r in range(1, n + 1)]
        ud_vr = [vr[f"u_delayed[{c}]"] for c in range(1, m + 1)]
        u_vr = [vr[f"u[{c}]"] for c in range(1, m + 1)]
        for k in range(len(times)):
            xs.append(fmu.getReal(x_vr))
            uds.append(fmu.getReal(ud_vr))
            if k + 1 < len(times):
                fmu.setInteger([vr["sigma"]], [int(sigmas[k])])
                fmu.setReal(u_vr, list(us[k]))
                fmu.doStep(times[k], times[k + 1] - times[k])
        fmu.terminate()
    finally:
        fmu.freeInstance()
    return np.array(xs), np.array(uds)


def _simulate_fmi3(unzipdir: str, md, spec: PlantSpec, times, us, sigmas):
    from fmpy.fmi3 import FMU3Slave

    vr = {v.name: v.valueReference for v in md.modelVariables}
    n, m = spec.n_states, spec.n_inputs
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="validate")
    fmu.instantiate()
    try:
        fmu.enterInitializationMode(startTime=times[0])
        for name in ("D", "max_state_norm", "x0", "u_history", "A", "B"):
            fmu.setFloat64([vr[name]], [float(v) for v in np.ravel(getattr(spec, name))])
        fmu.setInt32([vr["integrator"], vr["max_buffer_samples"]],
                     [INTEGRATORS[spec.integrator], spec.max_buffer_samples])
        fmu.exitInitializationMode()
        xs, uds = [], []
        for k in range(len(times)):
            xs.append(fmu.getFloat64([vr["x"]], nValues=n))
            uds.append(fmu.getFloat64([vr["u_delayed"]], nValues=m))
            if k + 1 < len(times):
                fmu.setInt32([vr["sigma"]], [int(sigmas[k])])
                fmu.setFloat64([vr["u"]], [float(v) for v in us[k]])
                fmu.doStep(times[k], times[k + 1] - times[k])
        fmu.terminate()
    finally:
        fmu.freeInstance()
    return np.array(xs), np.array(uds)


def _check_simulation(path: Path, unzipdir: str, md, dims) -> list[str]:
    n, m, p = dims
    spec = _test_system(n, m, p)
    rng = np.random.default_rng(7)
    steps = np.concatenate([np.full(6, 0.1), rng.uniform(0.03, 0.2, 10), np.full(6, 0.05)])
    times = np.concatenate([[0.0], np.cumsum(steps)])
    us = rng.standard_normal((len(times), m))
    sigmas = np.arange(len(times)) // 3 % p + 1
    problems = []
    xs, _ = _simulate(path, unzipdir, md, spec, times, us, sigmas)
    ref = _reference(spec, times, us, sigmas)
    err = np.max(np.abs(xs - ref) / np.maximum(np.abs(ref), 1.0))
    if not err <= EXACT_RTOL:
        problems.append(f"exact integration differs from scipy.linalg.expm by {err:.3g} "
                        f"(relative); expected <= {EXACT_RTOL}")
    # Timing: a unit step set at t_2 appears in u_delayed exactly at t_2 + D.
    h = 0.1
    for D in (0.3, 0.25):
        times = h * np.arange(12)
        us = np.where(np.arange(12)[:, None] >= 2, 1.0, 0.0) * np.ones(m)
        step = PlantSpec(A=spec.A, B=spec.B, D=D, x0=spec.x0, u_history=np.zeros(m))
        _, uds = _simulate(path, unzipdir, md, step, times, us, np.ones(12, dtype=int))
        first = int(np.argmax(uds[:, 0] == 1.0)) if np.any(uds[:, 0] == 1.0) else None
        want = int(np.ceil((2 * h + D) / h - 1e-9))
        if first != want:
            problems.append(f"timing contract: with D = {D} and h = {h}, a step set at t = "
                            f"{2 * h:g} appears in u_delayed at index {first}; expected {want}")
    return problems


def validate_plant_fmu(path: str | Path) -> list[str]:
    """Validate a plant FMU built by :func:`fmus.build_plant_fmu`.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.

    Returns
    -------
    list of str
        Every problem found; empty if the FMU passes fmpy's validation and this FMU's
        contract (variables, flags, exactness vs scipy.linalg.expm, timing).
    """
    from fmpy import extract, read_model_description
    from fmpy.validation import validate_fmu

    path = Path(path)
    if not path.is_file():
        return [f"{path}: no such file"]
    if not zipfile.is_zipfile(path):
        return [f"{path}: not a zip archive (an FMU is a zip file)"]
    problems = [f"fmpy: {p}" for p in validate_fmu(str(path))]
    if problems:
        return problems
    md = read_model_description(str(path))
    dims = _dimensions(md)
    if dims is None:
        return problems + ["cannot find x[1..n], u[1..m] and A[i,r,c] among the variables"]
    problems += _check_flags(md, dims) + _check_variables(md, dims)
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    platform = "x86_64-linux" if md.fmiVersion.startswith("3.") else "linux64"
    binary = f"binaries/{platform}/{model_identifier(*dims)}.so"
    if binary not in names:
        problems.append(f"{binary} is missing")
    if not any(s.startswith("sources/") and s.endswith(".c") for s in names):
        problems.append("sources/ holds no C files")
    if problems:
        return problems
    unzipdir = tempfile.mkdtemp(prefix="swdelay-validate-")
    try:
        extract(str(path), unzipdir=unzipdir)
        problems += _check_simulation(path, unzipdir, md, dims)
    except Exception as exc:  # an FMU that fails at run time is a problem, not a crash
        problems.append(f"co-simulation failed: {type(exc).__name__}: {exc}")
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    return problems
