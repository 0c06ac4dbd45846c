"""CoSimulation is plant-agnostic: an FMU built here with PythonFMU, driven via a port map."""

import textwrap

import numpy as np
import pytest

from orchestrator.cosim import CoSimulation, PortMap
from orchestrator.signals import SwitchingSignal
from swdelay.errors import ConfigurationError

pythonfmu = pytest.importorskip("pythonfmu")

CART = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


    class Cart(Fmi2Slave):
        """Double integrator; the input gain is 1 in regime 1 and 2 in regime 2."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.pos, self.vel, self.force, self.regime = 0.0, 0.0, 0.0, 1
            self.pos0, self.vel0 = 1.0, 0.0
            self.register_variable(Real("pos", causality=Fmi2Causality.output))
            self.register_variable(Real("vel", causality=Fmi2Causality.output))
            self.register_variable(Real("force", causality=Fmi2Causality.input))
            self.register_variable(Integer("regime", causality=Fmi2Causality.input,
                                           variability=Fmi2Variability.discrete))
            for name in ("pos0", "vel0"):
                self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                            variability=Fmi2Variability.fixed))

        def exit_initialization_mode(self):
            self.pos, self.vel = self.pos0, self.vel0

        def do_step(self, current_time, step_size):
            a = self.force * (1.0 if self.regime == 1 else 2.0)
            self.pos += self.vel * step_size + 0.5 * a * step_size ** 2
            self.vel += a * step_size
            return True
''')


@pytest.fixture(scope="module")
def cart_fmu(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cart")
    script = folder / "Cart.py"
    script.write_text(CART)
    return pythonfmu.FmuBuilder.build_FMU(script, dest=folder)


class PD:
    """u = -kp pos - kd vel, duck-typed like controllers.base.Controller."""

    n_states, n_inputs, n_modes, h = 2, 1, 2, 0.01

    def __init__(self):
        self.tau, self.prediction = 0.0, np.zeros(2)

    def reset(self, t0=0.0, x0=None, u_history=None):
        self.prediction = np.zeros(2)

    def __call__(self, t, x, sigma):
        self.prediction = x.copy()
        return np.array([-2.0 * x[0] - 3.0 * x[1]])


def test_an_fmu_swdelay_did_not_generate_runs_through_a_port_map(cart_fmu):
    sig = SwitchingSignal([0.0, 0.5], [1, 2])
    ports = PortMap(states=["pos", "vel"], inputs=["force"], mode="regime")
    with CoSimulation(cart_fmu, ports) as sim:
        res = sim.run(PD(), sig, 0.01, 2.0, start_values={"pos0": 0.5, "vel0": 1.0})
    assert res.status == "ok" and len(res.df) == 201
    x = np.array([0.5, 1.0])
    expected = [x.copy()]
    for k in range(200):
        a = (-2.0 * x[0] - 3.0 * x[1]) * (1.0 if k < 50 else 2.0)
        x = np.array([x[0] + x[1] * 0.01 + 0.5 * a * 1e-4, x[1] + a * 0.01])
        expected.append(x.copy())
    np.testing.assert_allclose(res.x, np.array(expected), rtol=1e-12, atol=1e-12)
    assert res.attrs["ports"]["states"] == ["pos", "vel"]
    assert "plant" not in res.attrs
    assert res.df["u_delayed[1]"].isna().all()
    assert res.cost("trapezoid") > 0


def test_unknown_start_values_of_a_foreign_fmu(cart_fmu):
    ports = PortMap(states=["pos", "vel"], inputs=["force"], mode="regime")
    with CoSimulation(cart_fmu, ports) as sim, pytest.raises(ConfigurationError) as info:
        sim.run(PD(), SwitchingSignal([0.0], [1]), 0.01, 1.0,
                start_values={"mass": 1.0, "pos": 0.0})
    assert "'mass': no such variable" in str(info.value)
    assert "'pos': causality 'output'" in str(info.value)


def test_default_ports_need_x_outputs(cart_fmu):
    with pytest.raises(ConfigurationError, match=r"no state outputs \(x\[i\]\)"):
        CoSimulation(cart_fmu)
