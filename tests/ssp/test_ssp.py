"""loop.ssp: SSP 1.0 schema validation, and the paper's loop run by libcosim.

The libcosim run (libcosimpy, the Open Simulation Platform's engine, fixed-step Jacobi)
against ``swdelay simulate``'s run (fmpy, the timing contract): J computed from libcosim's
recorded x and u equals swdelay's J to 1e-9 relative, and the states at t = 1, 5, 10 agree
to 1e-9, for U1, U2 and the exact predictor.
"""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from fmus import plant_fmu
from orchestrator import CoSimulation, Scenario
from orchestrator.ssp import export_ssp, jacobi_plant_values, validate_ssd
from swdelay.errors import ConfigurationError


@pytest.fixture(scope="module")
def paper():
    return Scenario.load("paper")


@pytest.fixture(scope="module")
def loops(paper, tmp_path_factory):
    root = tmp_path_factory.mktemp("ssp")
    return {law: export_ssp(paper, root / f"loop-{law}.ssp", controller=law)
            for law in ("U1", "U2", "exact")}


def test_ssd_validates_against_the_ssp10_schema(loops):
    for path in loops.values():
        validate_ssd(path)
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
        assert names == {"SystemStructure.ssd", "resources/plant.fmu",
                         "resources/controller.fmu", "resources/signal.fmu"}


def test_ssd_content_read_back_with_pyssp(loops, tmp_path):
    from pyssp_standard.ssd import SSD

    with zipfile.ZipFile(loops["U1"]) as zf:
        zf.extractall(tmp_path)
    with SSD(tmp_path / "SystemStructure.ssd") as ssd:
        names = [e.name for e in ssd.system.elements]
        links = {(c.start_element, c.start_connector, c.end_element, c.end_connector)
                 for c in ssd.system.connections}
        assert ssd.default_experiment.start_time == 0.0
        assert ssd.default_experiment.stop_time == 10.0
        plant = ssd.system.elements[0]
        values = {p["name"]: p["type_value"].parameter["value"]
                  for p in plant.parameter_bindings[0].ssv.parameters}
    assert names == ["plant", "controller", "signal"]
    assert links == {("plant", "x[1]", "controller", "x[1]"),
                     ("plant", "x[2]", "controller", "x[2]"),
                     ("controller", "u[1]", "plant", "u[1]"),
                     ("signal", "sigma", "plant", "sigma"),
                     ("signal", "sigma", "controller", "sigma")}
    assert float(values["D"]) == 1.0 - 0.001          # the Jacobi rule: D - h


def test_a_broken_ssd_is_refused(loops, tmp_path):
    with zipfile.ZipFile(loops["U1"]) as zf:
        text = zf.read("SystemStructure.ssd").decode()
    bad = tmp_path / "bad.ssd"
    bad.write_text(text.replace('kind="input"', 'kind="sideways"', 1))
    with pytest.raises(ConfigurationError, match="not a valid SSP 1.0 SSD"):
        validate_ssd(bad)
    with pytest.raises(ConfigurationError, match="cannot read the SSD"):
        validate_ssd(tmp_path / "missing.ssd")


def test_export_refuses_to_overwrite_and_a_delay_not_above_h(paper, loops):
    with pytest.raises(ConfigurationError, match="exists; refusing to overwrite"):
        export_ssp(paper, loops["U1"], controller="U1")
    spec = paper.plant_spec()
    with pytest.raises(ConfigurationError, match=r"plant.D = 1.0 must exceed the step h = 1.0"):
        jacobi_plant_values(spec, 1.0)


def _run_libcosim(ssp, tmp_path, steps):
    cosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimObserver import CosimObserver

    folder = tmp_path / ssp.stem
    with zipfile.ZipFile(ssp) as zf:
        zf.extractall(folder)
    execution = cosim.CosimExecution.from_ssp_file(str(folder))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for name, i in index.items()}
    x_refs = [refs["plant"]["x[1]"], refs["plant"]["x[2]"]]
    u_refs = [refs["controller"]["u[1]"]]
    X, U = [], []
    for _ in range(steps):
        assert execution.step(1)
        X.append(observer.last_real_values(index["plant"], x_refs))
        U.append(observer.last_real_values(index["controller"], u_refs))
    return np.array(X), np.array(U)


@pytest.mark.slow
@pytest.mark.parametrize("law", ["U1", "U2", "exact"])
def test_libcosim_runs_the_loop_like_swdelay(paper, loops, law, tmp_path):
    spec = paper.plant_spec()
    h, T = paper.simulation.h, paper.simulation.T
    steps = round(T / h)
    with CoSimulation(plant_fmu(spec)) as sim:
        ref = sim.run(paper.controller(law), paper.signal(), h=h, T=T,
                      start_values=spec.start_values())
    assert ref.status == "ok"
    X, U = _run_libcosim(loops[law], tmp_path, steps)
    # after libcosim's step k the plant shows x(t_{k+1}) and the controller u_k
    got = ref.df.copy()
    got.loc[1:, ["x[1]", "x[2]"]] = X
    got.loc[: steps - 1, "u[1]"] = U[:, 0]
    from orchestrator.results import SimulationResult

    mirrored = SimulationResult(got, dict(ref.attrs), ref.status, ref.message)
    J_ref, J_cosim = ref.cost(), mirrored.cost()
    assert abs(J_cosim - J_ref) <= 1e-9 * J_ref, (J_cosim, J_ref)
    x_ref = ref.df[["x[1]", "x[2]"]].to_numpy()
    scale = np.max(np.abs(x_ref))     # over-the-run relative, as tests/controller_fmu
    for t in (1.0, 5.0, 10.0):
        k = round(t / h)
        assert np.max(np.abs(X[k - 1] - x_ref[k])) <= 1e-9 * scale, (t, X[k - 1], x_ref[k])
