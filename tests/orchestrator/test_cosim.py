"""CoSimulation with the swdelay plant FMU: the timing contract, reuse, every failure path."""

import logging
import os

import numpy as np
import pytest

from orchestrator.cosim import CoSimulation, PortMap
from orchestrator.signals import SwitchingSignal
from swdelay.errors import ConfigurationError, DimensionError, FMUError

H = 1e-3


def _values(paper, **changes):
    values = paper.start_values()
    values.update(changes)
    return values


def test_a_step_commanded_at_t_k_reaches_u_delayed_at_t_k_plus_D(paper, paper_sim, scripted):
    controls = np.zeros((2001, 1))
    controls[300:] = 1.0                       # step commanded at t = 0.3
    res = paper_sim.run(scripted(controls), SwitchingSignal([0.0], [1]), H, 2.0,
                        start_values=_values(paper))
    assert res.status == "ok"
    ud = res.df["u_delayed[1]"].to_numpy()
    k_on = int(np.flatnonzero(ud > 0.5)[0])
    assert res.time[k_on] == pytest.approx(1.3, abs=1e-12)
    assert np.all(ud[:k_on] == 0.0)
    assert len(res.df) == 2001 and res.time[-1] == pytest.approx(2.0)
    np.testing.assert_array_equal(res.df["u[1]"].to_numpy()[:-1], controls[:-1, 0])


def test_sigma_is_recorded_on_the_grid(paper, paper_sim, scripted):
    sig = SwitchingSignal([0.0, 0.25, 0.5], [2, 3, 1])
    res = paper_sim.run(scripted(np.zeros((1, 1))), sig, H, 1.0, start_values=_values(paper))
    sigma = res.df["sigma"].to_numpy()
    assert sigma[249] == 2 and sigma[250] == 3 and sigma[500] == 1


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_sigma_follows_the_signal_from_t0(paper, paper_sim, engine):
    """A run from t0 > 0 samples sigma at t0 + k h, not at k h (oracle: ``mode_at``); the
    exact predictor, which reads the signal itself, accepts those modes."""
    sig, t0 = paper.signal(), 1.5
    for controller in (paper.controller(), paper.controller(type="exact")):
        res = paper_sim.run(controller, sig, H, 0.5, start_values=_values(paper), t0=t0,
                            engine=engine)
        assert res.status == "ok"
        want = [sig.mode_at(t0 + k * H) for k in range(len(res.df))]
        np.testing.assert_array_equal(res.df["sigma"].to_numpy(), want)
        assert res.time[0] == pytest.approx(t0)
    assert want[0] == 1 and want[-1] == 3             # the switch at 1.826 is inside


def test_t0_before_the_signal_or_off_its_grid_is_refused(paper, paper_sim, scripted):
    with pytest.raises(ConfigurationError, match=r"t0 = -0.5 lies before"):
        paper_sim.run(scripted(np.zeros((1, 1))), paper.signal(), H, 1.0, t0=-0.5)
    sig = SwitchingSignal([0.0, 0.5], [1, 2])
    with pytest.raises(ConfigurationError, match=r"0.5 not on the grid t0 \+ k h \(t0 = 0.0005"):
        paper_sim.run(scripted(np.zeros((1, 1))), sig, H, 1.0, t0=0.0005)


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_instants_before_t0_need_not_lie_on_its_grid(paper, paper_sim, engine):
    """t0 = 0.0005 is no multiple of h: the signal's start 0.0 lies before it and only
    decides the mode at t0; the later instants are on the grid t0 + k h (oracle:
    ``mode_at``). The exact predictor, which places the signal on the grid of 0 when it is
    built, refuses such a signal in one line."""
    t0 = 0.0005
    sig = SwitchingSignal([0.0, 0.2005, 0.5005, 1.4005], [1, 3, 2, 1])
    want = [sig.mode_at(t0 + k * H) for k in range(1001)]
    assert want[0] == want[199] == 1 and want[200] == want[499] == 3 and want[500] == 2
    res = paper_sim.run(paper.controller(signal=sig), sig, H, 1.0,
                        start_values=_values(paper), t0=t0, engine=engine)
    assert res.status == "ok"
    np.testing.assert_array_equal(res.df["sigma"].to_numpy(), want)
    with pytest.raises(ConfigurationError, match=r"0.2005 is not on the grid t0 \+ k h"):
        paper.controller(type="exact", signal=sig)


def test_reuse_with_reset_gives_identical_runs(paper, paper_sim):
    sig = paper.signal()
    first = paper_sim.run(paper.controller(), sig, H, 2.0, start_values=_values(paper))
    instance, folder = paper_sim._fmu, paper_sim._unzipdir
    again = paper_sim.run(paper.controller(), sig, H, 2.0, start_values=_values(paper))
    other = paper_sim.run(paper.controller(), sig, H, 2.0,
                          start_values=_values(paper, **{"x0[1]": 2.0}))
    assert first.df.equals(again.df)
    assert paper_sim._fmu is instance and paper_sim._unzipdir == folder   # one instance
    assert other.df["x[1]"].iloc[0] == 2.0
    assert first.attrs["fmu_sha256"] == again.attrs["fmu_sha256"]
    assert first.attrs["plant"]["D"] == 1.0
    assert first.attrs["controller"]["name"] == "U1"


def test_unknown_and_non_settable_start_values_are_all_listed(paper, paper_sim, scripted):
    bad = {"Dd": 1.0, "x[1]": 2.0, "A[4,1,1]": 0.0, "integrator": "fast"}
    with pytest.raises(ConfigurationError) as info:
        paper_sim.run(scripted(np.zeros((1, 1))), paper.signal(), H, 1.0, start_values=bad)
    msgs = info.value.problems
    assert len(msgs) == 4
    assert any("'Dd': no such variable" in m for m in msgs)
    assert any("'x[1]': causality 'output'" in m and "cannot be set" in m for m in msgs)
    assert any("'A[4,1,1]': no such variable" in m for m in msgs)
    assert any("'integrator': expected an integer" in m for m in msgs)


def test_a_schedule_off_the_grid_is_an_error_naming_the_instant(paper, paper_sim, scripted):
    sig = SwitchingSignal([0.0, 0.5004], [1, 2])
    with pytest.raises(ConfigurationError, match=r"0.5004 not on the grid h = 0.001"):
        paper_sim.run(scripted(np.zeros((1, 1))), sig, H, 1.0, start_values=_values(paper))


def test_controller_and_fmu_dimensions_must_agree(paper, paper_sim, scripted):
    with pytest.raises(DimensionError, match=r"controller.n_states = 3 but the FMU has 2"):
        paper_sim.run(scripted(np.zeros((1, 1)), n_states=3), paper.signal(), H, 1.0)
    with pytest.raises(DimensionError, match=r"controller.n_inputs = 2 but the FMU has 1"):
        paper_sim.run(scripted(np.zeros((1, 2))), paper.signal(), H, 1.0)
    with pytest.raises(DimensionError, match="signal uses mode 3 but the controller has 2"):
        paper_sim.run(scripted(np.zeros((1, 1)), n_modes=2), paper.signal(), H, 1.0)
    with pytest.raises(DimensionError, match="controller.h = 0.01 differs"):
        paper_sim.run(scripted(np.zeros((1, 1)), h=0.01), paper.signal(), H, 1.0)
    with pytest.raises(ConfigurationError, match="not a multiple of h"):
        paper_sim.run(scripted(np.zeros((1, 1))), paper.signal(), H, 1.0005)


def test_fmu_error_mid_run_keeps_the_partial_result(paper, paper_sim, scripted, caplog):
    values = _values(paper, max_state_norm=50.0)
    with caplog.at_level(logging.DEBUG, logger="swdelay.fmu"):
        res = paper_sim.run(scripted(np.zeros((1, 1))), paper.signal(), H, 10.0,
                            start_values=values)
    assert res.status == "diverged"
    assert "diverged" in res.message and "fmi2DoStep" in res.message
    assert 1 < len(res.df) < 10_001
    assert np.all(np.isfinite(res.x))
    assert np.linalg.norm(res.x[-1]) <= 50.0
    assert any(r.name == "swdelay.fmu" and "diverged" in r.getMessage() for r in caplog.records)
    # the instance recovers: the next run on the same CoSimulation is fine
    ok = paper_sim.run(paper.controller(), paper.signal(), H, 1.0, start_values=_values(paper))
    assert ok.status == "ok" and len(ok.df) == 1001


def test_a_rejected_parameter_raises_fmu_error_and_the_instance_recovers(paper, paper_sim,
                                                                           scripted):
    with pytest.raises(FMUError, match="initialization failed"):
        paper_sim.run(scripted(np.zeros((1, 1))), paper.signal(), H, 1.0,
                      start_values=_values(paper, D=-1.0))
    ok = paper_sim.run(paper.controller(), paper.signal(), H, 0.5, start_values=_values(paper))
    assert ok.status == "ok"


@pytest.mark.parametrize("step", [0, 10, 1000])       # 1000: the last grid point
def test_non_finite_controller_output_stops_the_run(paper, paper_sim, scripted, step):
    controls = np.zeros((1001, 1))
    controls[step] = np.nan
    res = paper_sim.run(scripted(controls), paper.signal(), H, 1.0, start_values=_values(paper))
    assert res.status == "diverged"
    assert res.message == (f"the controller returned a non-finite control [nan] at "
                           f"t = {step * H:g}")
    assert len(res.df) == step + 1


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_wall_clock_limit(paper, paper_sim, engine):
    res = paper_sim.run(paper.controller(), paper.signal(), H, 10.0,
                        start_values=_values(paper), timeout=1e-6, engine=engine)
    assert res.status == "timeout" and "wall-clock limit" in res.message
    # a limit already past when the first step ends stops both engines there
    assert len(res.df) == 1 and "reached at t = 0.001" in res.message


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "1", True])
def test_a_wall_clock_limit_that_is_not_positive_seconds_is_refused(paper, paper_sim,
                                                                   paper_fmu, bad):
    """0 and -1 stopped the Python loop at once and meant no limit to the compiled engine;
    NaN was taken by both."""
    with pytest.raises(ConfigurationError, match=r"timeout: .* is not a finite number of "
                                                 r"seconds > 0"):
        paper_sim.run(paper.controller(), paper.signal(), H, 1.0, timeout=bad)
    with pytest.raises(ConfigurationError, match=r"timeout: "):
        CoSimulation(paper_fmu, timeout=bad)


@pytest.mark.parametrize("bad", ["0", float("nan"), None])
def test_t0_that_is_not_a_finite_number_is_refused(paper, paper_sim, bad):
    with pytest.raises(ConfigurationError, match=r"t0: .* is not a finite number"):
        paper_sim.run(paper.controller(), paper.signal(), H, 1.0, t0=bad)


def test_numpy_numbers_are_numbers_for_t0_and_the_limit(paper, paper_sim):
    res = paper_sim.run(paper.controller(), paper.signal(), H, 0.1, t0=np.int64(2),
                        timeout=np.int64(60), start_values=_values(paper))
    assert res.status == "ok" and res.time[0] == 2.0


def test_bad_ports_and_files(paper_fmu, tmp_path):
    with pytest.raises(ConfigurationError) as info:
        CoSimulation(paper_fmu, PortMap(states=["x[1]", "q"], inputs=["x[2]"], mode="mode"))
    msgs = "\n".join(info.value.problems)
    assert "state port 'q': no such variable" in msgs
    assert "input port 'x[2]': causality 'output', expected 'input'" in msgs
    assert "mode port 'mode': no such variable" in msgs
    with pytest.raises(ConfigurationError, match="does not exist"):
        CoSimulation(tmp_path / "none.fmu")
    broken = tmp_path / "broken.fmu"
    broken.write_bytes(b"not a zip")
    with pytest.raises(ConfigurationError, match="cannot read the model description"):
        CoSimulation(broken)


def test_close_removes_the_extracted_fmu(paper, paper_fmu):
    sim = CoSimulation(paper_fmu)
    sim.run(paper.controller(), paper.signal(), H, 0.1, start_values=_values(paper))
    folder = sim._unzipdir
    assert os.path.isdir(folder)
    with sim:
        pass
    assert not os.path.exists(folder)


def test_simulate_accepts_keyword_overrides(paper_sim):
    from orchestrator import simulate

    res = simulate("paper", controller="exact", simulation__T=0.5, cosim=paper_sim)
    assert res.status == "ok" and len(res.df) == 501
    assert res.attrs["scenario"]["controller"]["type"] == "exact"
    with pytest.raises(ConfigurationError, match="unknown key"):
        simulate("paper", simulation__Tend=0.5, cosim=paper_sim)
