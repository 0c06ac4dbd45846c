"""The FMI 3.0 plant from the same model.c: validators, arrays, states, equal to FMI 2.0."""

from __future__ import annotations

import subprocess
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from fmus import PlantSpec, build_plant_fmu, validate_plant_fmu
from fmus.build import model_identifier
from fmus.variables import fmi2_value_references, plant_variables

FMI3_FUNCTIONS_HEADER = "fmus/common/include/fmi3Functions.h"


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """FMI 2 and FMI 3 plants with n = 3, m = 2, p = 4, extracted."""
    root = tmp_path_factory.mktemp("fmi3")
    out = {}
    for version in (2, 3):
        path = build_plant_fmu(3, 2, 4, out=root / f"plant{version}.fmu", fmi_version=version)
        out[version] = (path, extract(str(path), unzipdir=str(root / f"x{version}")))
    return out


def random_plant(seed=3) -> PlantSpec:
    rng = np.random.default_rng(seed)
    A = 0.5 * rng.standard_normal((4, 3, 3)) - 0.2 * np.eye(3)
    return PlantSpec(A=A, B=rng.standard_normal((4, 3, 2)), D=0.37,
                     x0=rng.standard_normal(3), u_history=rng.standard_normal(2))


class Driver:
    """The same calls on an FMI 2 or an FMI 3 instance, by FMI 2 element name."""

    def __init__(self, version, path, unzipdir, name="p"):
        md = read_model_description(str(path))
        self.version, self.logs = version, []
        cls = FMU3Slave if version == 3 else FMU2Slave
        self.fmu = cls(guid=md.guid, unzipDirectory=unzipdir,
                       modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        if version == 3:
            self.fmu.instantiate(logMessage=lambda env, s, c, m: self.logs.append(m.decode()))
            self.table = {v.name: v for v in plant_variables(3, 2, 4)}
        else:
            self.fmu.instantiate()
            self.vr = fmi2_value_references(3, 2, 4)

    def initialize(self, spec: PlantSpec):
        if self.version == 3:
            self.fmu.enterInitializationMode(startTime=0.0)
            t = self.table
            for name in ("D", "max_state_norm", "x0", "u_history", "A", "B"):
                value = np.ravel(getattr(spec, name))
                self.fmu.setFloat64([t[name].vr3], list(map(float, value)))
            self.fmu.setInt32([t["integrator"].vr3, t["max_buffer_samples"].vr3],
                              [1, spec.max_buffer_samples])
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
            start = spec.start_values()
            reals = {k: v for k, v in start.items() if isinstance(v, float)}
            ints = {k: v for k, v in start.items() if isinstance(v, int)}
            self.fmu.setReal([self.vr[k] for k in reals], list(reals.values()))
            self.fmu.setInteger([self.vr[k] for k in ints], list(ints.values()))
        self.fmu.exitInitializationMode()

    def step(self, t, h, u, sigma):
        if self.version == 3:
            self.fmu.setInt32([self.table["sigma"].vr3], [int(sigma)])
            self.fmu.setFloat64([self.table["u"].vr3], list(map(float, u)))
        else:
            self.fmu.setInteger([self.vr["sigma"]], [int(sigma)])
            self.fmu.setReal([self.vr["u[1]"], self.vr["u[2]"]], list(map(float, u)))
        self.fmu.doStep(t, h)

    def outputs(self) -> np.ndarray:
        if self.version == 3:
            return np.array(self.fmu.getFloat64([self.table["x"].vr3,
                                                 self.table["u_delayed"].vr3], nValues=5))
        names = ["x[1]", "x[2]", "x[3]", "u_delayed[1]", "u_delayed[2]"]
        return np.array(self.fmu.getReal([self.vr[k] for k in names]))

    def serialize(self) -> bytes:
        state = self.fmu.getFMUState() if self.version == 3 else self.fmu.getFMUstate()
        if self.version == 3:
            blob = self.fmu.serializeFMUState(state)
            self.fmu.freeFMUState(state)
        else:
            blob = self.fmu.serializeFMUstate(state)
            self.fmu.freeFMUstate(state)
        return bytes(blob)


def schedule(seed=9, steps=40):
    rng = np.random.default_rng(seed)
    hs = np.concatenate([np.full(10, 0.1), rng.uniform(0.02, 0.2, steps - 10)])
    times = np.concatenate([[0.0], np.cumsum(hs)])
    return times, rng.standard_normal((steps, 2)), np.arange(steps) // 5 % 4 + 1


def drive(driver, spec, times, us, sigmas):
    driver.initialize(spec)
    rows = [driver.outputs()]
    for k in range(len(times) - 1):
        driver.step(times[k], times[k + 1] - times[k], us[k], sigmas[k])
        rows.append(driver.outputs())
    return np.array(rows)


# ------------------------------------------------------------------ validators
def test_fmpy_validation_fmutool_and_own_contract_on_fmi3(pair):
    path, _ = pair[3]
    assert validate_fmu(str(path)) == []
    proc = subprocess.run(["fmutool", "-input", str(path), "-check"], capture_output=True,
                          text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "No semantic error against the FMI-3 standard" in out, out
    assert "ERROR" not in out.upper().replace("NO SEMANTIC ERROR", ""), out
    md = read_model_description(str(path))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == model_identifier(3, 2, 4)
    by = {v.name: v for v in md.modelVariables}
    assert [int(d.start) for d in by["A"].dimensions] == [4, 3, 3]
    assert by["sigma"].type == "Int32" and by["time"].causality == "independent"
    assert validate_plant_fmu(path) == [] and validate_plant_fmu(pair[2][0]) == []


def test_own_validator_can_fail_on_fmi3(pair, monkeypatch):
    from fmus import validate as fv

    real = fv._reference
    monkeypatch.setattr(fv, "_reference", lambda *a: real(*a) * (1 + 1e-8))
    problems = validate_plant_fmu(pair[3][0])
    assert any("differs from scipy.linalg.expm" in p for p in problems), problems


def test_exports_every_fmi3_function_and_nothing_else(pair, tmp_path):
    from pathlib import Path

    header = (Path(__file__).resolve().parents[2] / FMI3_FUNCTIONS_HEADER).read_text()
    wanted = {line.split()[1] for line in header.splitlines()
              if line.startswith("#define fmi3") and "fmi3FullName" in line}
    path, _ = pair[3]
    with zipfile.ZipFile(path) as zf:
        so = tmp_path / "plant.so"
        so.write_bytes(zf.read(f"binaries/x86_64-linux/{model_identifier(3, 2, 4)}.so"))
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                        text=True, check=True).stdout
    exported = {line.split()[-1] for line in nm.splitlines() if " T " in line}
    assert len(wanted) > 70 and exported == wanted


# ------------------------------------------------------------------ equal to FMI 2
def test_random_plant_fmi3_equals_fmi2_bit_for_bit(pair):
    """n = 3, m = 2, p = 4, D not a multiple of h, variable steps, mode switches."""
    spec, (times, us, sigmas) = random_plant(), schedule()
    runs, blobs = {}, {}
    for version, (path, unzipdir) in pair.items():
        d = Driver(version, path, unzipdir)
        runs[version] = drive(d, spec, times, us, sigmas)
        blobs[version] = d.serialize()
        d.fmu.freeInstance()
    assert np.all(np.isfinite(runs[2])) and runs[2].tobytes() == runs[3].tobytes()
    # The same versioned state blob: equal but for the GUID (bytes 16..63) and checksum.
    a, b = blobs[2], blobs[3]
    assert a[:8] == b"SWDELAY\0" and a[:16] == b[:16] and a[64:-8] == b[64:-8]


def test_paper_loop_through_fmi3_equals_fmi2(tmp_path, monkeypatch):
    from orchestrator.cosim import CoSimulation
    from orchestrator.scenario import Scenario

    monkeypatch.setenv("SWDELAY_CACHE", str(tmp_path / "cache"))
    scenario = Scenario.load("paper", ["simulation.T=3.0"])
    spec = scenario.plant_spec()
    frames = {}
    for version in (2, 3):
        path = build_plant_fmu(2, 1, 3, out=tmp_path / f"p{version}.fmu", fmi_version=version)
        with CoSimulation(path) as sim:
            result = sim.run(scenario.controller(signal=scenario.signal()), scenario.signal(),
                             scenario.simulation.h, scenario.simulation.T,
                             start_values=spec.start_values())
        assert result.ok, result.message
        frames[version] = result.df
    assert list(frames[2].columns) == list(frames[3].columns)
    assert frames[2].to_numpy().tobytes() == frames[3].to_numpy().tobytes()


# ------------------------------------------------------------------ states
def test_fmi3_state_round_trip_bit_for_bit(pair):
    path, unzipdir = pair[3]
    spec, (times, us, sigmas) = random_plant(4), schedule(5)
    d = Driver(3, path, unzipdir, "a")
    d.initialize(spec)
    for k in range(15):
        d.step(times[k], times[k + 1] - times[k], us[k], sigmas[k])
    state = d.fmu.getFMUState()
    blob = d.serialize()

    def rest(driver):
        out = []
        for k in range(15, 35):
            driver.step(times[k], times[k + 1] - times[k], us[k], sigmas[k])
            out.append(driver.outputs())
        return np.array(out)

    first = rest(d)
    d.fmu.setFMUState(state)
    second = rest(d)
    d.fmu.freeFMUState(state)
    other = Driver(3, path, unzipdir, "b")
    restored = other.fmu.deserializeFMUState(blob)
    other.fmu.setFMUState(restored)
    other.fmu.freeFMUState(restored)
    third = rest(other)
    assert first.tobytes() == second.tobytes() == third.tobytes()
    for x in (d, other):
        x.fmu.freeInstance()


# ------------------------------------------------------------------ arrays and errors
def test_fmi3_array_sizes_outputs_and_fixed_parameters(pair):
    path, unzipdir = pair[3]
    d = Driver(3, path, unzipdir)
    t = d.table
    d.fmu.enterInitializationMode(startTime=0.5)
    with pytest.raises(FMICallException):
        d.fmu.setFloat64([t["A"].vr3], [0.0] * 35)            # A has 4 * 3 * 3 = 36
    assert any("nValues = 35, but the value references take 36 values" in m for m in d.logs)
    d.fmu.reset()
    d.fmu.enterInitializationMode(startTime=0.5)
    d.fmu.setFloat64([t["A"].vr3, t["D"].vr3], [0.0] * 36 + [0.2])
    d.fmu.exitInitializationMode()
    assert d.fmu.getFloat64([0, t["D"].vr3]) == [0.5, 0.2]          # time and D
    with pytest.raises(FMICallException):
        d.fmu.setFloat64([t["D"].vr3], [0.3])
    assert any("D is a fixed parameter" in m for m in d.logs)
    d.fmu.reset()
    d.initialize(random_plant())
    with pytest.raises(FMICallException):
        d.fmu.setFloat64([t["x"].vr3], [0.0] * 3)
    assert any("is an output (x)" in m for m in d.logs)
    d.fmu.reset()
    d.initialize(random_plant())
    with pytest.raises(FMICallException):
        d.fmu.setInt32([t["sigma"].vr3], [5])
    assert any("sigma = 5 rejected: the mode must be in 1..4" in m for m in d.logs)
    d.fmu.freeInstance()


def test_fmi3_wrong_token_and_unsupported_calls(pair):
    path, unzipdir = pair[3]
    md = read_model_description(str(path))
    bad = FMU3Slave(guid="{wrong}", unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bad")
    messages = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        bad.instantiate(logMessage=lambda env, s, c, m: messages.append(m.decode()))
    assert any("wrong instantiationToken" in m for m in messages)
    d = Driver(3, path, unzipdir)
    d.initialize(random_plant())
    raw = d.fmu._functions                                  # the ctypes functions, no wrapper
    assert raw["fmi3EnterEventMode"](d.fmu.component) == 3  # fmi3Error
    assert any("fmi3EnterEventMode: not supported" in m for m in d.logs)
    assert raw["fmi3GetFloat32"](d.fmu.component, None, 0, None, 0) == 0   # empty call: OK
    d.fmu.freeInstance()


def test_fmpy_simulate_runs_the_fmi3_defaults(pair, tmp_path):
    from fmpy import simulate_fmu

    path, _ = pair[3]
    result = simulate_fmu(str(path))
    assert result["time"][-1] == pytest.approx(10.0)
