"""Many small random configurations against the Python controllers: the index edge cases.

Sizes n in 1..5, m in max(1, n - 2)..min(n, 3), p in 1..4; D_c from one step (N = 1) to 40 steps;
tau_d shorter and longer than D_c; true delays shorter and longer than D_c; both
discretisations; dwell knowledge on and off; direct and running sums; t0 != 0. Each run
covers several horizons with switches at any step, from a random nonzero input history,
and must agree with the Python controller (same exponential) to 1e-12 norm-wise. (Fed
random states in open loop, a predictor is an IIR filter of its own outputs; h <= 0.02
keeps that filter from growing so fast that the comparison measures its conditioning.)
"""

from __future__ import annotations

import numpy as np
import pytest
from core_support import twin
from scipy.signal import place_poles
from support.systems import TOL, normwise

from controllers import _tables, predictors
from controllers.exact import ExactPredictor
from orchestrator import SwitchingSignal


def _config(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    m = int(rng.integers(max(1, n - 2), min(n, 3) + 1))
    p = int(rng.integers(1, 5))
    h = float(rng.choice([0.005, 0.01, 0.02]))
    poles = -np.arange(1.0, n + 1.0)
    for _ in range(10_000):     # a well-conditioned design: gains below 50
        A = rng.normal(scale=0.3, size=(p, n, n))
        B = rng.normal(size=(p, n, m))
        K = np.stack([-place_poles(A[i], B[i], poles).gain_matrix for i in range(p)])
        A_bar, B_bar = A.mean(axis=0), B.mean(axis=0)
        K_bar = -place_poles(A_bar, B_bar, poles).gain_matrix
        if max(np.abs(K).max(), np.abs(K_bar).max()) < 50:
            break
    N = int(rng.choice([1, 2, 3, int(rng.integers(4, 41))]))
    n_d = int(rng.integers(1, 2 * N + 3))
    history = str(rng.choice(["own", "published"]))
    N_true = max(1, N + int(rng.integers(-N + 1, 6))) if history == "published" else None
    return dict(rng=rng, n=n, m=m, p=p, h=h, A=A, B=B, K=K, A_bar=A_bar, B_bar=B_bar,
                K_bar=K_bar, N=N, n_d=n_d, history=history, N_true=N_true,
                discretization=str(rng.choice(["exact", "compat"])),
                dwell=bool(rng.integers(0, 2)), running=bool(rng.integers(0, 2)),
                kind=str(rng.choice(["U1", "U2", "exact", "single-mode"])))


def _python(cfg, signal):
    common = {"delay": cfg["N"] * cfg["h"], "h": cfg["h"],
              "discretization": cfg["discretization"]}
    hist = {"history": cfg["history"],
            "true_delay": None if cfg["N_true"] is None else cfg["N_true"] * cfg["h"]}
    A, B, K = cfg["A"], cfg["B"], cfg["K"]
    kind = cfg["kind"]
    if kind == "U1":
        return predictors.AveragePredictor(A, B, cfg["A_bar"], cfg["B_bar"], cfg["K_bar"],
                                           tau_d=cfg["n_d"] * cfg["h"],
                                           use_dwell_time=cfg["dwell"], **common, **hist)
    if kind == "U2":
        return predictors.AveragingPredictor(A, B, K, tau_d=cfg["n_d"] * cfg["h"],
                                             use_dwell_time=cfg["dwell"], **common, **hist)
    if kind == "exact":
        return ExactPredictor(A, B, K, signal=signal, **common, **hist)
    return predictors.SingleModePredictor(A, B, K, mode=cfg["p"], **common)


@pytest.mark.parametrize("seed", range(60))
def test_random_configuration(seed, plant_expm, monkeypatch):
    cfg = _config(seed)
    rng = cfg["rng"]
    if cfg["running"]:
        monkeypatch.setattr(_tables.SlidingSum, "direct_size", 0)
    steps = 6 * cfg["N"] + 30
    t0 = 3 * cfg["h"]
    modes, mode = [], 1
    while len(modes) < steps + cfg["N"] + 2:
        modes += [mode] * int(rng.integers(1, cfg["N"] + 3))
        mode = 1 + (mode + int(rng.integers(0, max(cfg["p"] - 1, 1)))) % cfg["p"]
    modes = np.array(modes)
    cuts = np.flatnonzero(np.diff(modes)) + 1
    signal = SwitchingSignal(np.concatenate([[0.0], cuts * cfg["h"] + t0]),
                             np.concatenate([[modes[0]], modes[cuts]]))
    py = _python(cfg, signal)
    c = twin(py, direct_max=-1 if cfg["running"] else 10**12)
    u_hist = rng.normal(size=cfg["m"])
    x0 = rng.normal(size=cfg["n"])
    py.reset(t0, x0=x0, u_history=u_hist)
    c.reset(t0, x0=x0, u_history=u_hist)
    us, ps = ([], []), ([], [])
    for k in range(steps):
        x = rng.normal(size=cfg["n"])
        t = t0 + k * cfg["h"]
        for i, ctrl in enumerate((py, c)):
            us[i].append(ctrl(t, x, int(modes[k])))
            ps[i].append(ctrl.prediction)
        assert py.tau == c.tau, k
    label = {key: cfg[key] for key in ("kind", "n", "m", "p", "N", "n_d", "history", "N_true",
                                       "discretization", "dwell", "running")}
    assert normwise(us[1], us[0]) < TOL, label
    assert normwise(ps[1], ps[0]) < TOL, label
