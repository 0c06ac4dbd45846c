"""Cross-checks of the spectral results in the real loop: FMU co-simulation via fmpy.

The analysis itself has no FMU in the loop; these runs put its claims to the test with
:class:`orchestrator.cosim.CoSimulation` and the plant FMU (exact integrator):

- :func:`frozen_growth`: a mode held for ever; the growth rate of |z_k| (z_k = (x_k,
  u_{k-1}, ..., u_{k-N})) measured from window maxima in the second half of a long run,
  against ln(rho)/h.
- :func:`periodic_verdict`: a periodic signal; the project's one stability verdict
  :func:`orchestrator.results.is_stable` on a horizon long enough for the predicted
  growth or decay to reach a factor 4 over half of it, against rho < 1.
"""

from __future__ import annotations

import math

import numpy as np

from orchestrator.results import decay_ratio, is_stable
from orchestrator.signals import SwitchingSignal
from orchestrator.stability.build import scenario_controller, scenario_matrices

__all__ = ["frozen_growth", "periodic_verdict", "lifted_norm"]


def _cosim(scenario, h):
    from fmus import plant_fmu
    from fmus.spec import PlantSpec
    from orchestrator.cosim import CoSimulation

    spec = PlantSpec(scenario.plant.A, scenario.plant.B, scenario.controller_delay,
                     x0=np.array(scenario.plant.x0), u_history=np.array(scenario.plant.u_history),
                     integrator="exact", max_state_norm=1e300)
    return CoSimulation(plant_fmu(spec)), spec.start_values()


def lifted_norm(x, u, L):
    """|z_k| for k >= L from a recording (a direct window sum: no cancellation)."""
    u2 = np.sum(u ** 2, axis=1)
    win = np.lib.stride_tricks.sliding_window_view(u2, L).sum(axis=1)
    k = np.arange(L, len(x))
    return np.sqrt(np.sum(x[k] ** 2, axis=1) + win[k - L]), k


def _columns(res, prefix, count):
    return res.df[[f"{prefix}[{i + 1}]" for i in range(count)]].to_numpy()


def frozen_growth(scenario, kind: str, mode: int, h: float, rate: float) -> dict:
    """Simulated growth rate of |z| with mode ``mode`` (1-based) for ever, vs ``rate``."""
    n, m = scenario.n_states, scenario.n_inputs
    T = float(min(300.0, max(30.0, 20.0 / max(abs(rate), 1e-9))))
    T = round(T / h) * h
    sig = SwitchingSignal([0.0], [mode])
    ctrl = scenario_controller(scenario, kind, h, signal=sig)
    sim, start = _cosim(scenario, h)
    with sim:
        res = sim.run(ctrl, sig, h=h, T=T, start_values=start)
    N = int(round(scenario.controller_delay / h))
    z, k = lifted_norm(_columns(res, "x", n), _columns(res, "u", m), N)
    t = k * h
    w = int(round(2.0 / h))
    a = int(np.searchsorted(t, T / 2))
    b = len(t) - w
    sim_rate = (math.log(z[b:].max()) - math.log(z[a:a + w].max())) / (t[b] - t[a])
    return {"controller": kind, "mode": mode, "h": h, "T": T, "status": res.status,
            "rate_spectral": rate, "rate_simulated": sim_rate,
            "rel_diff": abs(sim_rate - rate) / abs(rate)}


def periodic_verdict(scenario, kind: str, signal: dict, tau_d: float, h: float,
                     rho: float) -> dict:
    """Co-simulate a periodic signal and compare ``is_stable`` with rho < 1."""
    n = scenario.n_states
    dwells = [float(d) for d in signal["dwells"]]
    period = sum(dwells)
    rate = math.log(rho) / period if rho > 0 else -10.0
    T = min(2000.0, max(8 * period, 2 * math.log(4.0) / max(abs(rate), 1e-9)))
    reps = int(math.ceil(T / period))
    T = reps * period
    starts = np.concatenate([[0.0], np.cumsum(np.tile(dwells, reps + 1))[:-1]])
    sig = SwitchingSignal(np.round(starts, 9), np.tile(np.asarray(signal["modes"]), reps + 1))
    ctrl = scenario_controller(scenario, kind, h, tau_d=tau_d, signal=sig,
                               mats=scenario_matrices(scenario))
    sim, start = _cosim(scenario, h)
    with sim:
        res = sim.run(ctrl, sig, h=h, T=T, start_values=start)
    time_ = res.df["time"].to_numpy()
    x = _columns(res, "x", n)
    stable = res.status == "ok" and is_stable(time_, x, T)
    return {"controller": kind, "signal": signal, "tau_d": tau_d, "h": h, "T": T,
            "rho": rho, "status": res.status, "decay_ratio": decay_ratio(time_, x, T),
            "is_stable": bool(stable), "agrees": bool(stable == (rho < 1.0))}
