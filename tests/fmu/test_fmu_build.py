"""Building the FMU: validators, cache, concurrency, sources, PlantSpec, validate_plant_fmu."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from plant_helpers import Plant

from fmus import PlantSpec, build_plant_fmu, plant_fmu, validate_plant_fmu
from fmus import build as fb
from swdelay.errors import ConfigurationError, DimensionError, FMUError

FMI2_FUNCTIONS = """fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate
fmi2FreeInstance fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode
fmi2Terminate fmi2Reset fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal
fmi2SetInteger fmi2SetBoolean fmi2SetString fmi2GetFMUstate fmi2SetFMUstate fmi2FreeFMUstate
fmi2SerializedFMUstateSize fmi2SerializeFMUstate fmi2DeSerializeFMUstate
fmi2GetDirectionalDerivative fmi2EnterEventMode fmi2NewDiscreteStates
fmi2EnterContinuousTimeMode fmi2CompletedIntegratorStep fmi2SetTime fmi2SetContinuousStates
fmi2GetDerivatives fmi2GetEventIndicators fmi2GetContinuousStates
fmi2GetNominalsOfContinuousStates fmi2SetRealInputDerivatives fmi2GetRealOutputDerivatives
fmi2DoStep fmi2CancelStep fmi2GetStatus fmi2GetRealStatus fmi2GetIntegerStatus
fmi2GetBooleanStatus fmi2GetStringStatus""".split()


# ------------------------------------------------------------------ validators
@pytest.mark.parametrize("dims", [(1, 1, 1), (2, 1, 3), (3, 2, 2), (5, 3, 4)])
def test_fmpy_validation_and_own_contract(build, dims):
    fmu = build(*dims)
    assert validate_fmu(str(fmu.path)) == []
    assert validate_plant_fmu(fmu.path) == []


def test_fmu_manipulation_toolbox_checker(fmu213):
    proc = subprocess.run(["fmutool", "-input", str(fmu213.path), "-check"],
                          capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "ERROR" not in out.upper().replace("NO SEMANTIC ERROR", ""), out
    assert "No semantic error" in out, out


def test_exports_every_fmi2_function_and_nothing_else(fmu213, tmp_path):
    with zipfile.ZipFile(fmu213.path) as zf:
        so = tmp_path / "plant.so"
        so.write_bytes(zf.read(f"binaries/linux64/{fmu213.md.coSimulation.modelIdentifier}.so"))
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                        text=True, check=True).stdout
    exported = {line.split()[-1] for line in nm.splitlines() if " T " in line}
    assert exported == set(FMI2_FUNCTIONS)


def test_sources_recompile_for_a_third_party(fmu213, tmp_path):
    with zipfile.ZipFile(fmu213.path) as zf:
        zf.extractall(tmp_path)
        names = zf.namelist()
    md = read_model_description(str(fmu213.path))
    src = tmp_path / "sources"
    listed = [f.strip() for f in
              (tmp_path / "modelDescription.xml").read_text().split('<File name="')[1:]]
    listed = [f.split('"')[0] for f in listed]
    assert sorted(listed) == sorted(p.name for p in src.glob("*.c"))
    assert "documentation/build.txt" in names
    out = tmp_path / "rebuilt.so"
    subprocess.run(["gcc", "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra",
                    "-Wpedantic", "-Werror", "-I.", *sorted(p.name for p in src.glob("*.c")),
                    "-o", str(out), "-lm"], cwd=src, check=True, capture_output=True)
    import ctypes
    lib = ctypes.CDLL(str(out))
    lib.fmi2GetVersion.restype = ctypes.c_char_p
    assert lib.fmi2GetVersion() == b"2.0"
    assert md.guid in (src / "config.h").read_text()


def test_capability_flags(fmu213):
    cs = fmu213.md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate
    assert cs.canSerializeFMUstate and not cs.canInterpolateInputs
    assert not cs.canNotUseMemoryManagementFunctions
    assert not cs.canBeInstantiatedOnlyOncePerProcess
    assert cs.maxOutputDerivativeOrder == 0
    assert fmu213.md.variableNamingConvention == "structured"


def test_variables_and_value_references(fmu213):
    md = fmu213.md
    by = {v.name: v for v in md.modelVariables}
    assert [by[f"x[{r}]"].valueReference for r in (1, 2)] == [0, 1]
    assert by["u_delayed[1]"].valueReference == 2 and by["u[1]"].valueReference == 3
    assert (by["D"].causality, by["D"].variability) == ("parameter", "fixed")
    assert (by["sigma"].type, by["sigma"].causality, by["sigma"].max) == ("Integer", "input",
                                                                         "3")
    assert by["A[3,2,2]"].valueReference == by["A[1,1,1]"].valueReference + 11
    assert by["B[1,1,1]"].valueReference == by["A[3,2,2]"].valueReference + 1
    refs = [v.valueReference for v in md.modelVariables]
    assert len(set(refs)) == len(refs)                       # distinct across types too
    assert by["sigma"].valueReference == by["B[3,2,1]"].valueReference + 1
    outputs = [u.variable.name for u in md.outputs]
    assert outputs == ["x[1]", "x[2]", "u_delayed[1]"]
    assert all(u.dependencies == [] for u in md.outputs)     # no direct feedthrough


def test_compiled_start_values_match_xml(build):
    rng = np.random.default_rng(0)
    spec = PlantSpec(A=rng.standard_normal((2, 3, 3)), B=rng.standard_normal((2, 3, 2)),
                     D=0.123456789012345, x0=[1e-300, -2.5, 3.0], u_history=[0.1, -0.2],
                     integrator="euler", max_state_norm=123.0, max_buffer_samples=777)
    fmu = build(3, 2, 2, spec=spec, name="start_values.fmu")
    by = {v.name: v for v in fmu.md.modelVariables}
    plant = Plant(fmu)
    try:
        plant.fmu.setupExperiment(startTime=0.0)
        plant.fmu.enterInitializationMode()
        for name, value in spec.start_values().items():
            v = by[name]
            assert float(v.start) == value, name
            got = (plant.fmu.getInteger([v.valueReference])[0] if v.type == "Integer"
                   else plant.fmu.getReal([v.valueReference])[0])
            assert got == value, name
    finally:
        plant.free()


# ------------------------------------------------------------------ cache
def test_cache_hit_does_not_rebuild(private_cache):
    spec = PlantSpec.default(2, 2, 2)
    first = plant_fmu(spec)
    mtime = first.stat().st_mtime_ns
    for _ in range(100):
        again = plant_fmu(spec)
    assert again == first and first.stat().st_mtime_ns == mtime
    assert first.parent == private_cache / "fmus"
    fb._memo.clear()                                   # a new process: still no rebuild
    assert plant_fmu(spec) == first and first.stat().st_mtime_ns == mtime


def test_content_hash_and_guid(fmu213):
    a = PlantSpec.default(2, 1, 3)
    b = dataclasses.replace(a, D=1.5)
    assert fb.guid_for(a) == fb.guid_for(b) == fmu213.md.guid       # values are parameters
    assert plant_fmu(a) == plant_fmu(b)
    assert fb.guid_for(a, bake=True) != fb.guid_for(b, bake=True)   # unless baked in
    assert fb.guid_for(a) != fb.guid_for(PlantSpec.default(2, 1, 2))


def test_build_to_out_and_dimension_mismatch(tmp_path):
    out = build_plant_fmu(2, 1, 3, out=tmp_path / "sub" / "p.fmu")
    assert out.is_file() and zipfile.is_zipfile(out)
    assert build_plant_fmu(2, 1, 3, out=tmp_path).name == "swdelay_plant_n2_m1_p3.fmu"
    with pytest.raises(DimensionError, match=r"spec has \(n, m, p\) = \(2, 1, 3\); "
                                             r"expected \(2, 2, 3\)"):
        build_plant_fmu(2, 2, 3, spec=PlantSpec.default(2, 1, 3))


@pytest.mark.slow
def test_concurrent_builds_of_the_same_fmu(tmp_path):
    script = textwrap.dedent("""
        import sys
        from fmus import PlantSpec, plant_fmu
        spec = PlantSpec.default(4, 1, 2)
        print(plant_fmu(PlantSpec(A=spec.A, B=spec.B, D=0.777)))
    """)
    env = {**os.environ, "SWDELAY_CACHE": str(tmp_path / "cache")}
    root = Path(__file__).resolve().parents[2]
    procs = [subprocess.Popen([sys.executable, "-c", script], env=env, cwd=root,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(3)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    paths = {o.strip() for o, _ in outs}
    assert len(paths) == 1
    files = list((tmp_path / "cache" / "fmus").glob("*.fmu"))
    assert [f.name for f in files] == [Path(paths.pop()).name]
    assert not list((tmp_path / "cache" / "fmus").glob("*.part"))   # no partial files left
    assert validate_fmu(str(files[0])) == []


def test_compiler_errors_are_reported(monkeypatch):
    spec = PlantSpec(A=[[[0.0]]], B=[[[1.0]]], D=0.4242)
    monkeypatch.setenv("CC", "false")
    with pytest.raises(FMUError, match="compiling the plant FMU failed"):
        build_plant_fmu(1, 1, 1, spec=spec)
    monkeypatch.setenv("CC", "no-such-compiler-swdelay")
    with pytest.raises(FMUError, match="C compiler 'no-such-compiler-swdelay' not found"):
        build_plant_fmu(1, 1, 1, spec=spec)
    assert not list(fb.cache_dir().glob("*.part"))


# ------------------------------------------------------------------ PlantSpec
def test_default_spec():
    spec = PlantSpec.default(3, 2, 4)
    assert spec.D == 1.0 and spec.integrator == "exact"
    np.testing.assert_array_equal(spec.A, np.zeros((4, 3, 3)))
    np.testing.assert_array_equal(spec.B[2], [[1, 0], [0, 1], [0, 0]])
    np.testing.assert_array_equal(spec.x0, np.zeros(3))
    with pytest.raises(DimensionError, match="n_states: 0 is not an integer >= 1"):
        PlantSpec.default(0, 1, 1)


def test_spec_is_frozen_and_hashable():
    spec = PlantSpec.default(2, 1, 1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.D = 3.0
    with pytest.raises(ValueError, match="read-only"):
        spec.A[0, 0, 0] = 1.0
    assert spec == PlantSpec.default(2, 1, 1) and len({spec, PlantSpec.default(2, 1, 1)}) == 1


def test_start_values_names():
    spec = PlantSpec(A=[[[1, 2], [3, 4]]], B=[[[5], [6]]], D=0.5, x0=[7, 8], u_history=[9],
                     integrator="euler")
    sv = spec.start_values()
    assert sv["A[1,2,1]"] == 3.0 and sv["B[1,2,1]"] == 6.0 and sv["x0[2]"] == 8.0
    assert sv["u_history[1]"] == 9.0 and sv["integrator"] == 2 and sv["D"] == 0.5
    assert isinstance(sv["max_buffer_samples"], int)


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"B": [[[1.0]], [[1.0], [2.0]]]}, DimensionError, r"B\[2\]: 2 rows, expected 1"),
    ({"A": [[[1.0, 0.0]], [[1.0, 0.0]]]}, DimensionError, "square"),
    ({"D": -1.0}, ConfigurationError, r"D: -1.0 is not > 0"),
    ({"D": float("nan")}, ConfigurationError, "D: nan is not finite"),
    ({"x0": [1.0, 2.0]}, DimensionError, "x0: 2 entries, expected 1"),
    ({"u_history": [float("inf")]}, ConfigurationError, "u_history: entry"),
    ({"integrator": "rk4"}, ConfigurationError, "integrator: 'rk4' is not one of"),
    ({"max_state_norm": 0}, ConfigurationError, "max_state_norm: 0.0 is not > 0"),
    ({"max_buffer_samples": 1}, ConfigurationError, "max_buffer_samples: 1 is not"),
    ({"x0": [1e12]}, ConfigurationError, r"\|x0\| = 1e\+12 exceeds max_state_norm"),
])
def test_spec_errors(kwargs, error, match):
    base = {"A": [[[0.0]], [[0.0]]], "B": [[[1.0]], [[1.0]]], "D": 1.0}
    with pytest.raises(error, match=match):
        PlantSpec(**{**base, **kwargs})


def test_the_norm_of_a_huge_x0_is_named_without_overflow(recwarn):
    """|x0| of entries near the float range is its true value (1.41421e+200), not inf,
    and no overflow warning escapes."""
    with pytest.raises(ConfigurationError, match=r"\|x0\| = 1\.41421e\+200 exceeds"):
        PlantSpec(A=[[[0.0, 0.0], [0.0, 0.0]]], B=[[[1.0], [1.0]]], D=1.0,
                  x0=[1e200, -1e200])
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


@pytest.mark.parametrize("entry", [1e200, 1e154])
def test_an_x0_whose_squares_overflow_is_refused_as_the_fmu_would(entry):
    """Below a huge max_state_norm, |x0| = 1.4e200 is no violation, but the FMU's check
    (sqrt of the sum of squares in doubles) overflows and refuses it at initialisation:
    the spec refuses it up front, naming the bound."""
    with pytest.raises(ConfigurationError, match=r"the sum of its squares overflows a double"
                                                 r".*below 1\.34e\+154"):
        PlantSpec(A=[[[0.0, 0.0], [0.0, 0.0]]], B=[[[1.0], [1.0]]], D=1.0,
                  x0=[entry, -entry], max_state_norm=1e300)
    PlantSpec(A=[[[0.0, 0.0], [0.0, 0.0]]], B=[[[1.0], [1.0]]], D=1.0,
              x0=[1e150, -1e150], max_state_norm=1e300)          # its squares are finite


def test_spec_reports_all_problems_at_once():
    with pytest.raises(ConfigurationError) as info:
        PlantSpec(A=[[[0.0]]], B=[[[1.0]]], D=0, integrator="x", max_state_norm=-1)
    assert len(info.value.problems) == 3


def test_from_toml(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent("""
        [simulation]
        h = 0.001
        integrator = "euler"
        [plant]
        D = 0.5
        x0 = [1.0, 0.0]
        [[plant.modes]]
        A = [[0.0, 1.0], [-1.0, 0.0]]
        B = [[0.0], [1.0]]
        [[plant.modes]]
        A = [[0.0, 1.0], [-2.0, 0.0]]
        B = [[0.0], [2.0]]
    """))
    spec = PlantSpec.from_toml(path)
    assert (spec.n_states, spec.n_inputs, spec.n_modes) == (2, 1, 2) and spec.D == 0.5
    assert spec.integrator == "euler"
    np.testing.assert_array_equal(spec.B[1], [[0.0], [2.0]])


@pytest.mark.parametrize(("text", "match"), [
    ("[other]\nx = 1\n", "missing \\[plant\\] table"),
    ("[plant]\nD = 1\n", "at least one \\[\\[plant.modes\\]\\]"),
    ("[plant]\n[[plant.modes]]\nA = [[0.0]]\nB = [[1.0]]\n", "needs D"),
    ("[plant]\nD = 1\nfoo = 2\n[[plant.modes]]\nA = [[0.0]]\nB = [[1.0]]\n",
     "unknown key\\(s\\) in \\[plant\\]: foo"),
    ("[plant]\nD = 1\n[[plant.modes]]\nA = [[0.0]]\n", "plant.modes\\[1\\].B: required"),
    ("[plant]\nD = 1\n[[plant.modes]]\nA = [[0.0]]\nB = [[1.0]]\nC = 1\n",
     "exactly the keys A and B"),
    ("[plant\n", "invalid TOML"),
])
def test_from_toml_errors(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigurationError, match=match):
        PlantSpec.from_toml(path)


SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "orchestrator" / "scenarios")
                   .glob("*.toml"))


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_shipped_scenarios_mean_the_same_plant_on_both_paths(path):
    """PlantSpec.from_toml and the scenario loader share swdelay.modes.parse_modes."""
    from orchestrator.scenario import Scenario

    spec = PlantSpec.from_toml(path)
    assert spec.n_modes >= 1 and spec.D > 0
    via_scenario = Scenario.load(path).plant_spec()
    assert spec == via_scenario, (spec, via_scenario)      # equal bit patterns (digest)


def test_flat_column_b_reads_as_a_column():
    """``B = [0, 1]`` for n = 2 is the column [[0], [1]] on both paths (it used to fail)."""
    plant = {"D": 1.0, "x0": [1.0, 0.0],
             "modes": [{"A": [[0.0, 1.0], [0.0, 0.0]], "B": [0.0, 1.0]}]}
    spec = PlantSpec.from_mapping(plant)
    np.testing.assert_array_equal(spec.B, [[[0.0], [1.0]]])
    with pytest.raises(ConfigurationError, match=r"plant.modes\[1\].B: 3 rows, expected 2"):
        PlantSpec.from_mapping({**plant, "modes": [{"A": [[0.0, 1.0], [0.0, 0.0]],
                                                    "B": [[0.0], [1.0], [2.0]]}]})


def test_from_toml_missing_file(tmp_path):
    with pytest.raises(ConfigurationError, match="cannot read"):
        PlantSpec.from_toml(tmp_path / "nope.toml")


# ------------------------------------------------------------------ validate_plant_fmu
def rewrite(src: Path, dst: Path, edit=None, drop=()):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = zin.read(item.filename)
            if edit and item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dst


def test_validate_reports_problems(fmu213, tmp_path):
    assert validate_plant_fmu(tmp_path / "missing.fmu") == [f"{tmp_path / 'missing.fmu'}: "
                                                             "no such file"]
    (tmp_path / "text.fmu").write_text("hello")
    assert "not a zip archive" in validate_plant_fmu(tmp_path / "text.fmu")[0]
    tunable = rewrite(fmu213.path, tmp_path / "tunable.fmu",
                      edit=lambda s: s.replace('name="D" valueReference="4" description='
                                               '"input delay (&gt; 0)" causality="parameter" '
                                               'variability="fixed"',
                                               'name="D" valueReference="4" description='
                                               '"input delay (&gt; 0)" causality="parameter" '
                                               'variability="tunable"'))
    problems = validate_plant_fmu(tunable)
    assert any("variable D" in p and "tunable" in p for p in problems), problems
    flags = rewrite(fmu213.path, tmp_path / "flags.fmu",
                    edit=lambda s: s.replace('canSerializeFMUstate="true"',
                                             'canSerializeFMUstate="false"'))
    assert any("canSerializeFMUstate" in p for p in validate_plant_fmu(flags))
    nobin = rewrite(fmu213.path, tmp_path / "nobin.fmu",
                    drop=("binaries/linux64/swdelay_plant_n2_m1_p3.so",))
    assert any("swdelay_plant_n2_m1_p3.so is missing" in p for p in validate_plant_fmu(nobin))


def test_validate_detects_wrong_numerics(fmu213, tmp_path, monkeypatch):
    """The exactness check can fail: perturb the reference and see it reported."""
    from fmus import validate as fv

    real = fv._reference
    monkeypatch.setattr(fv, "_reference", lambda *a: real(*a) * (1 + 1e-8))
    problems = validate_plant_fmu(fmu213.path)
    assert any("differs from scipy.linalg.expm" in p for p in problems), problems


def test_fmpy_simulate_fmu_variable_last_step(fmu213):
    """fmpy's own loop (stop time not a multiple of the step, so a shorter last step)."""
    from fmpy import simulate_fmu

    result = simulate_fmu(str(fmu213.path), stop_time=1.234, output_interval=0.1,
                          start_values={"D": 0.25}, input=np.array(
                              [(0.0, 1.0)], dtype=[("time", float), ("u[1]", float)]))
    assert result["time"][-1] == pytest.approx(1.234)
    np.testing.assert_allclose(result["x[1]"][-1], 1.234 - 0.25, rtol=1e-9)
