"""Every bad parameter, input or step is refused with a logged Error naming it.

The messages are the FMU's own (logged through the FMI logger and collected by
:class:`orchestrator.fmu_controller.FMUController` into its FMUError)."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from support.systems import paper_system

from fmus.controller.fmu import controller_fmu
from orchestrator.fmu_controller import FMUController
from swdelay.errors import ConfigurationError, DimensionError, FMUError


@pytest.fixture(scope="module")
def fmus_by_law():
    system = paper_system()
    return {kind: controller_fmu(system.python(kind).describe(), system.u_history)
            for kind in ("U1", "U2", "exact")}


BAD = [
    ("U1", {"h": -0.001}, r"h = -0.001 must be a finite number > 0"),
    ("U1", {"h": float("nan")}, r"h = nan must be a finite number > 0"),
    ("U1", {"delay": 1.0005}, r"delay = 1.0005 is not a multiple of the step h = 0.001"),
    ("U2", {"tau_d": 0.9005}, r"tau_d = 0.9005 is not a multiple of the step h"),
    ("U2", {"tau_d": 0.0}, r"tau_d: required by U2 with use_dwell_time"),
    ("U1", {"discretization": 3}, r"discretization = 3 must be 1 \(exact\) or 2 \(compat\)"),
    ("U2", {"history": 0}, r"history = 0 must be 1 \(own\) or 2 \(published\)"),
    ("U2", {"history": 2}, r"true_delay: required by history = published"),
    ("U1", {"use_dwell_time": 2}, r"use_dwell_time = 2 must be 0 or 1"),
    ("U1", {"A[1,2,1]": float("inf")}, r"A\[1,2,1\] = inf must be a finite number"),
    ("U1", {"K_bar[1,2]": float("nan")}, r"K_bar\[1,2\] = nan must be a finite number"),
    ("U2", {"K[3,1,1]": float("nan")}, r"K\[3,1,1\] = nan must be a finite number"),
    ("exact", {"signal_instants[3]": 1.0},
     r"signal.instants\[3\] = 1 is not after the previous instant 1.826"),
    ("exact", {"signal_modes[2]": 4}, r"signal"),
]


@pytest.mark.parametrize("kind,values,message", BAD)
def test_bad_parameter_is_refused_with_a_logged_error(fmus_by_law, kind, values, message):
    ctrl = FMUController(fmus_by_law[kind], values)
    with pytest.raises(FMUError, match=message):
        ctrl.reset(0.0)
    assert any(line.startswith("[Error]") for line in ctrl.log_tail)
    ctrl.close()


def test_good_parameters_after_a_refusal(fmus_by_law):
    """A refused initialization leaves nothing behind: the next reset works."""
    ctrl = FMUController(fmus_by_law["U1"], {"delay": 1.0005})
    with pytest.raises(FMUError):
        ctrl.reset(0.0)
    ctrl._values["delay"] = 1.0
    ctrl.reset(0.0)
    assert np.all(np.isfinite(ctrl(0.0, np.array([1.0, -1.0]), 1)))
    ctrl.close()


def test_unknown_or_malformed_parameters_are_refused_before_the_fmu(fmus_by_law):
    with pytest.raises(ConfigurationError, match="'K': no such parameter"):
        FMUController(fmus_by_law["U1"], {"K": np.zeros((3, 1, 2))})
    with pytest.raises(ConfigurationError, match="'x\\[1\\]': input, not a parameter"):
        FMUController(fmus_by_law["U1"], {"x[1]": 1.0})
    with pytest.raises(DimensionError, match="'A': 4 values; expected 12"):
        FMUController(fmus_by_law["U1"], {"A": np.zeros(4)})
    with pytest.raises(ConfigurationError, match="'history': expected an integer"):
        FMUController(fmus_by_law["U1"], {"history": 1.5})
    with pytest.raises(ConfigurationError, match="does not exist"):
        FMUController("/nonexistent/ctrl.fmu")


@pytest.mark.parametrize("x,sigma,message", [
    ([float("nan"), 0.0], 1, r"x\[1\] = nan rejected: inputs must be finite"),
    ([1.0, 0.0], 4, r"sigma = 4 rejected: the mode must be in 1..3"),
    ([1.0, 0.0], 0, r"sigma = 0 rejected"),
])
def test_bad_inputs_are_refused(fmus_by_law, x, sigma, message):
    ctrl = FMUController(fmus_by_law["U2"])
    ctrl.reset(0.0)
    with pytest.raises(FMUError, match=message):
        ctrl(0.0, np.array(x), sigma)
    ctrl.close()


@pytest.mark.parametrize("step,message", [
    (0.002, r"communicationStepSize = 0.002 is 2 samples of h = 0.001"),
    (0.0015, r"communicationStepSize = 0.0015 is not the controller's sample time h = 0.001"),
])
def test_a_step_other_than_h_is_refused(fmus_by_law, step, message):
    ctrl = FMUController(fmus_by_law["U1"])
    ctrl.reset(0.0)
    fmu = ctrl._fmu
    fmu.setReal([ctrl.variables["x[1]"].valueReference], [1.0])
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, step)
    assert any(message.replace("\\", "") in line for line in ctrl.log_tail), ctrl.log_tail
    ctrl.close()
