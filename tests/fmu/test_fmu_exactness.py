"""Numerics of the plant FMU against independent references.

- exact integrator vs a piecewise scipy.linalg.expm integration written here;
- Euler integrator vs a NumPy loop of X_{k+1} = X_k + h (A X_k + B u_{k-N});
- the timing contract: a step set at t_k appears in u_delayed exactly at t_k + D.
"""

from __future__ import annotations

import numpy as np
import pytest
from plant_helpers import matrices
from scipy.linalg import expm

RTOL = 1e-10


def random_modes(rng, p, n, m, unstable=True):
    """p random modes: some stable (shifted left), some unstable (shifted right)."""
    A = rng.standard_normal((p, n, n))
    for i in range(p):
        shift = 0.4 if (unstable and i % 2) else -0.6
        A[i] += (shift - np.max(np.linalg.eigvals(A[i]).real)) * np.eye(n)
    return A, rng.standard_normal((p, n, m))


def reference(A, B, D, x0, u_history, times, us, sigmas):
    """x(t_k) with u_j acting on [t_j + D, t_{j+1} + D) and u_history before t_0 + D."""
    n, m = B.shape[1], B.shape[2]
    starts = np.array([times[0]] + [t + D for t in times[:-1]])
    values = np.vstack([u_history, us[:-1]])

    def applied(s):
        return values[np.searchsorted(starts, s, side="right") - 1]

    x, out = np.array(x0, float), [np.array(x0, float)]
    for k in range(len(times) - 1):
        a, b = times[k], times[k + 1]
        cuts = [a] + [s for s in starts if a < s < b] + [b]
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            M = np.zeros((n + m, n + m))
            M[:n, :n], M[:n, n:] = A[sigmas[k] - 1], B[sigmas[k] - 1]
            E = expm(M * (hi - lo))
            x = E[:n, :n] @ x + E[:n, n:] @ applied(lo)
        out.append(x)
    return np.array(out)


def run(plant, params, times, us, sigmas):
    plant.initialize(times[0], **params)
    xs = [plant.x()]
    for k in range(len(times) - 1):
        plant.step(times[k], times[k + 1] - times[k], u=us[k], sigma=sigmas[k])
        xs.append(plant.x())
    return np.array(xs)


def relative_error(xs, ref):
    return np.max(np.linalg.norm(xs - ref, axis=1) / np.maximum(np.linalg.norm(ref, axis=1),
                                                                 1e-300))


@pytest.mark.parametrize("seed", range(6))
def test_exact_matches_expm_random_variable_steps(fmu322, make_plant, seed):
    rng = np.random.default_rng(seed)
    n, m, p = 3, 2, 2
    A, B = random_modes(rng, p, n, m)
    D = float(rng.uniform(0.02, 0.9))           # D / h is not an integer
    steps = rng.uniform(0.01, 0.25, 60)
    times = np.concatenate([[0.3], 0.3 + np.cumsum(steps)])
    us = rng.standard_normal((len(times), m))
    sigmas = rng.integers(1, p + 1, len(times))
    x0, uh = rng.standard_normal(n), rng.standard_normal(m)
    params = {"D": D, **matrices(A, B), **{f"x0[{r + 1}]": v for r, v in enumerate(x0)},
              **{f"u_history[{c + 1}]": v for c, v in enumerate(uh)}}
    xs = run(make_plant(fmu322), params, times, us, sigmas)
    ref = reference(A, B, D, x0, uh, times, us, sigmas)
    assert relative_error(xs, ref) <= RTOL


def test_exact_sub_step_delay_and_constant_grid(fmu213, make_plant):
    rng = np.random.default_rng(42)
    A, B = random_modes(rng, 3, 2, 1)
    for D, h in ((0.013, 0.05), (0.3, 0.1), (0.2501, 0.05)):
        times = h * np.arange(80)
        us = rng.standard_normal((80, 1))
        sigmas = np.arange(80) // 7 % 3 + 1                 # switches on the grid
        params = {"D": D, **matrices(A, B), "x0[1]": 1.0, "x0[2]": -0.5}
        xs = run(make_plant(fmu213), params, times, us, sigmas)
        ref = reference(A, B, D, [1.0, -0.5], [0.0], times, us, sigmas)
        assert relative_error(xs, ref) <= RTOL, (D, h)


def test_euler_matches_numpy_loop(fmu213, make_plant):
    rng = np.random.default_rng(3)
    A, B = random_modes(rng, 3, 2, 1)
    h, N, K = 0.01, 25, 400
    D = N * h
    us = rng.standard_normal((K, 1))
    sigmas = rng.integers(1, 4, K)
    x0, uh = np.array([0.7, -1.2]), np.array([0.4])
    params = {"D": D, "integrator": 2, **matrices(A, B), "x0[1]": x0[0], "x0[2]": x0[1],
              "u_history[1]": uh[0]}
    times = h * np.arange(K + 1)
    xs = run(make_plant(fmu213), params, times, np.vstack([us, us[:1]]), np.append(sigmas, 1))
    X, ref = x0.copy(), [x0.copy()]
    for i in range(K):
        u = us[i - N] if i >= N else uh
        s = sigmas[i] - 1
        X = X + h * (A[s] @ X + B[s] @ u)
        ref.append(X)
    np.testing.assert_allclose(xs, np.array(ref), rtol=1e-12, atol=1e-14)


def test_euler_and_exact_differ(fmu213, make_plant):
    """Guard against the integrator parameter being ignored."""
    A = np.array([[[0.0, 1.0], [-4.0, -0.5]]] * 3)
    B = np.array([[[0.0], [1.0]]] * 3)
    times, us, sig = 0.05 * np.arange(40), np.ones((40, 1)), np.ones(40, dtype=int)
    base = {"D": 0.1, **matrices(A, B), "x0[1]": 1.0}
    exact = run(make_plant(fmu213), base, times, us, sig)
    euler = run(make_plant(fmu213), {**base, "integrator": 2}, times, us, sig)
    assert np.max(np.abs(exact - euler)) > 1e-3


@pytest.mark.parametrize(("h", "D"), [(1e-3, 0.05), (0.1, 0.3), (0.1, 0.7), (0.04, 2.0),
                                      (1e-3, 0.0505), (0.1, 0.25), (0.1, 0.03)])
def test_timing_contract_step_appears_at_t_plus_D(fmu213, make_plant, h, D):
    k0 = 7
    K = k0 + int(np.ceil(D / h)) + 5
    plant = make_plant(fmu213)
    plant.initialize(0.0, D=D)
    ud = [plant.u_delayed()[0]]
    xs = [plant.x()[0]]
    for k in range(K):
        plant.step(k * h, (k + 1) * h - k * h, u=1.0 if k >= k0 else 0.0)
        ud.append(plant.u_delayed()[0])
        xs.append(plant.x()[0])
    t = h * np.arange(K + 1)
    first = int(np.argmax(np.array(ud) == 1.0))
    # a step set at t_k0 shows exactly at the first grid point >= t_k0 + D
    assert first == int(np.ceil(round((k0 * h + D) / h, 9)))
    # default plant: A = 0, B = [1; 0], so x1(t) = max(0, t - (t_k0 + D)) exactly
    np.testing.assert_allclose(xs, np.maximum(0.0, t - (k0 * h + D)), rtol=1e-12, atol=1e-12)


def test_timing_contract_long_run_grid_from_counter(fmu213, make_plant):
    """10^5 steps of h = 1e-3 with t_k = k h: u_k reaches u_delayed at exactly k + N."""
    h, N, K = 1e-3, 250, 100_000
    plant = make_plant(fmu213)
    plant.initialize(0.0, D=N * h)
    vr_u, vr_ud = plant.vr["u[1]"], plant.vr["u_delayed[1]"]
    fmu = plant.fmu
    mismatches = 0
    for k in range(K):
        if k >= N and fmu.getReal([vr_ud])[0] != float(k - N):
            mismatches += 1
        fmu.setReal([vr_u], [float(k)])
        fmu.doStep(k * h, h)
    assert mismatches == 0


def test_u_history_acts_before_delay(fmu213, make_plant):
    plant = make_plant(fmu213)
    plant.initialize(0.0, D=0.35, **{"u_history[1]": 2.0})
    np.testing.assert_array_equal(plant.u_delayed(), [2.0])
    for k in range(10):
        plant.step(0.1 * k, 0.1, u=-1.0)
    # x1 = 2 * 0.35 - 1 * (1.0 - 0.35)
    np.testing.assert_allclose(plant.x()[0], 2 * 0.35 - (1.0 - 0.35), rtol=1e-13)


def test_sigma_applies_over_the_whole_step(fmu213, make_plant):
    A = np.zeros((3, 2, 2))
    B = np.array([[[1.0], [0.0]], [[2.0], [0.0]], [[3.0], [0.0]]])
    plant = make_plant(fmu213)
    plant.initialize(0.0, D=0.05, **matrices(A, B), **{"u_history[1]": 1.0})
    plant.step(0.0, 0.1, u=1.0, sigma=3)
    np.testing.assert_allclose(plant.x(), [0.3, 0.0], rtol=1e-14)
    plant.step(0.1, 0.1, u=1.0, sigma=2)
    np.testing.assert_allclose(plant.x(), [0.5, 0.0], rtol=1e-14)


def test_jittered_communication_points_accepted(fmu213, make_plant):
    """fmpy-style time stamps t0 + k h with +-1 ulp jitter give the exact-grid result."""
    h, D = 0.1, 0.3
    plant, ref = make_plant(fmu213), make_plant(fmu213)
    plant.initialize(0.0, D=D)
    ref.initialize(0.0, D=D)
    rng = np.random.default_rng(0)
    for k in range(200):
        t = k * h
        tj = np.nextafter(t, np.inf) if rng.random() < 0.5 else np.nextafter(t, -np.inf)
        tj = t if k == 0 else tj
        plant.step(tj, (k + 1) * h - tj, u=float(k % 5))
        ref.step(t, h, u=float(k % 5))
        np.testing.assert_array_equal(plant.u_delayed(), ref.u_delayed())
    np.testing.assert_allclose(plant.x(), ref.x(), rtol=1e-12)
