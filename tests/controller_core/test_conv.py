"""U1's and U2's input sum as a blocked FFT convolution (``fmus/controller/conv.c``).

The FFT form computes the same sum as the folded c(l) summed directly (``direct_max`` at
least the window), so the folded form is its oracle: over random configurations (U1 and
U2, both discretisations, both histories with the true delay longer and shorter, dwell
logic on and off with tau_d below and above D_c, block sizes from 2 to 32) every u agrees
to 1e-12 of the run's largest. A state saved in the middle of a run and restored into a
controller that has run on other inputs continues with the same bits. Two levels of
blocks are checked the same way, and the Python controller is a second oracle, on the
shared systems. Measured when written: at most 6.2e-15 against the folded sum over 197
random configurations (5 seeds of a throwaway script like the first test); against the
Python controller (its scipy expm included) 8.3e-13 on the paper's system and 1.0e-13 on
the random one.
"""

from __future__ import annotations

import numpy as np
import pytest
from core_support import twin

from controllers.predictors import AveragingPredictor
from fmus.controller import CompiledController
from orchestrator.signals import SwitchingSignal
from swdelay.errors import ConfigurationError
from swdelay.linalg import zoh

FOLDED = 10**12
H = 0.01


def _configuration(seed: int):
    """(kind, positional arrays, keyword parameters, block size, switching signal)."""
    rng = np.random.default_rng(seed)
    n, m, p = int(rng.integers(1, 4)), int(rng.integers(1, 3)), int(rng.integers(1, 4))
    N = int(rng.integers(40, 300))
    A = rng.normal(size=(p, n, n)) * 0.3
    B = rng.normal(size=(p, n, m))
    K = rng.normal(size=(p, m, n)) * 0.2
    kind = ("U1", "U2")[seed % 2]
    n_d = int(rng.integers(1, 2 * N))
    kw = {"h": H, "delay": N * H, "discretization": ("exact", "compat")[(seed // 2) % 2],
          "history": ("own", "published")[(seed // 4) % 2], "tau_d": n_d * H,
          "use_dwell_time": bool((seed // 8) % 2 == 0)}
    if kw["history"] == "published":
        kw["true_delay"] = (N + int(rng.integers(-N // 4, 40))) * H
    if kind == "U1":
        kw.update(A_bar=A.mean(0), B_bar=B.mean(0), K_bar=K.mean(0))
        arrays = (A, B)
    else:
        arrays = (A, B, K)
    block = int(2 ** rng.integers(1, 6))
    steps = 4 * N + 300
    modes = np.ones(steps, dtype=np.int32)
    k = 0
    while k < steps:
        dwell = int(rng.integers(max(1, n_d // 2), 2 * n_d + 2))
        modes[k:k + dwell] = rng.integers(1, p + 1)
        k += dwell
    states = rng.normal(size=(steps, n))
    return kind, arrays, kw, block, modes, states, rng.normal(size=m)


@pytest.mark.parametrize("seed", range(48))
def test_the_fft_form_is_the_folded_sum_and_resumes_from_a_state_with_the_same_bits(seed):
    kind, arrays, kw, block, modes, states, u_history = _configuration(seed)
    folded = CompiledController(kind, *arrays, direct_max=FOLDED, **kw)
    fft = CompiledController(kind, *arrays, conv_block=block, **kw)
    assert folded.input_sum == ("folded", ())
    assert fft.input_sum == ("fft", (block,))
    for c in (folded, fft):
        c.reset(0.0, u_history=u_history)
    want = folded.step_many(states, modes, record=False)
    cut = len(states) // 3 + seed
    first = fft.step_many(states[:cut], modes[:cut], record=False)
    blob = fft.get_state()
    rest = fft.step_many(states[cut:], modes[cut:], record=False)
    got = np.vstack([first, rest])
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
    resumed = CompiledController(kind, *arrays, conv_block=block, **kw)
    resumed.step_many(3 * states[:cut], modes[:cut], record=False)    # spectra of its own
    resumed.set_state(blob)
    assert np.array_equal(resumed.step_many(states[cut:], modes[cut:], record=False), rest)


@pytest.mark.parametrize("history", ["own", "published"])
def test_two_levels_of_blocks_are_the_folded_sum(history):
    """At n = 10, D/h = 3000, tau_d = 2 the cost model takes two levels (blocks of 32 and
    256 steps, or 16 and 128 with 70 inputs not final): with dwell windows (and switches
    faster than tau_d), both discretisations, a history ahead and behind."""
    rng = np.random.default_rng(11)
    p, n, m, N = 3, 10, 1, 3000
    A = rng.normal(size=(p, n, n)) * 0.3 / np.sqrt(n)
    B = rng.normal(size=(p, n, m))
    K = rng.normal(size=(p, m, n)) * 0.1
    steps = N + 2500
    modes = np.repeat(rng.integers(1, p + 1, steps // 300 + 1), 300)[:steps].astype(np.int32)
    states = rng.normal(size=(steps, n))
    for disc, true_delay in (("exact", N + 7), ("compat", N - 70)):
        kw = {"h": 1e-3, "delay": N * 1e-3, "tau_d": 2.0, "discretization": disc,
              "history": history}
        if history == "published":
            kw["true_delay"] = true_delay * 1e-3
        fft = CompiledController("U2", A, B, K, **kw)
        assert fft.input_sum[0] == "fft" and len(fft.input_sum[1]) == 2
        folded = CompiledController("U2", A, B, K, direct_max=FOLDED, **kw)
        want = folded.step_many(states, modes, record=False)
        got = fft.step_many(states, modes, record=False)
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


def test_the_fft_form_follows_the_python_controller(system):
    """U2 with dwell logic on the shared systems (D/h at least 600), in closed loop with an
    exactly discretised plant driven by noise, against the Python controller's own sums."""
    h = system.h
    N = max(int(round(system.D / h)), 600)
    py = AveragingPredictor(system.A, system.B, system.K, delay=N * h, h=h,
                            tau_d=system.tau_d, use_dwell_time=True)
    core = twin(py, conv_block=64)
    assert core.input_sum == ("fft", (64,))
    p, n, m = system.B.shape
    steps = 3 * N
    rng = np.random.default_rng(4)
    signal = SwitchingSignal.random(p, system.tau_d, 3 * system.tau_d, steps * h + 1.0, rng,
                                    grid=h)
    modes = np.asarray(signal.modes_on_grid(h, steps))
    noise = rng.standard_normal((steps, n)) * 0.05
    holds = [zoh(system.A[i], system.B[i], h) for i in range(p)]

    def run(step):
        x = np.ones(n)
        hist = np.zeros((steps + N, m))
        us = np.zeros((steps, m))
        for k in range(steps):
            us[k] = step(k * h, x, int(modes[k]))
            hist[k + N] = us[k]
            E, G = holds[modes[k] - 1]
            x = E @ x + G @ hist[k] + noise[k]
        return us

    py.reset(0.0)
    core.reset(0.0)
    want = run(py)
    got = run(core)
    assert len(set(modes.tolist())) > 1 and np.abs(want).max() > 0.1
    assert np.abs(got - want).max() <= 1e-11 * np.abs(want).max()


def _u2(p, N, n=2, **options):
    rng = np.random.default_rng(p * 7 + N)
    A = rng.normal(size=(p, n, n)) * 0.3
    B = rng.normal(size=(p, n, 1))
    K = rng.normal(size=(p, 1, n)) * 0.2
    return CompiledController("U2", A, B, K, h=1e-3, delay=N * 1e-3, tau_d=0.9, **options)


def test_the_cost_model_takes_the_fft_form_where_p_makes_the_tails_dear():
    assert _u2(30, 10000).input_sum[0] == "fft"     # 30 tails: the FFT's cost whatever p
    assert _u2(3, 10000).input_sum == ("running", ())
    assert _u2(3, 100).input_sum == ("folded", ())   # short enough to sum directly
    assert _u2(30, 10000, conv_block=-1).input_sum == ("running", ())
    assert _u2(30, 10000, direct_max=FOLDED).input_sum == ("folded", ())


def test_the_cost_model_counts_frequent_mask_raises_and_a_history_behind():
    """Each switch inside the dwell logic redoes two block products per level, and each
    running tail adds the inputs not yet final afresh at every step: with switches every 10
    steps the tails win, with 3000 inputs not final the FFT form does (a review measured
    5-9x and 4-22x slower steps when the model ignored these)."""
    rng = np.random.default_rng(2)
    p, n, N = 30, 2, 10000
    A, B, K = rng.normal(size=(p, n, n)) * 0.2, rng.normal(size=(p, n, 1)), np.ones((p, 1, n))
    common = {"h": 1e-3, "delay": N * 1e-3}
    assert CompiledController("U2", A, B, K, tau_d=0.9, **common).input_sum[0] == "fft"
    assert CompiledController("U2", A, B, K, tau_d=0.01, **common).input_sum == ("running", ())
    assert CompiledController("U2", A, B, K, tau_d=0.01, use_dwell_time=False,
                              **common).input_sum[0] == "fft"
    behind = CompiledController("U2", A[:3], B[:3], K[:3], tau_d=0.9, history="published",
                                true_delay=(N - 3000) * 1e-3, **common)
    assert behind.input_sum[0] == "fft"


@pytest.mark.parametrize("value", [2**63, -2**63 - 1, 2**64 + 64])
def test_an_option_outside_64_bits_is_refused(value):
    for name in ("conv_block", "direct_max"):
        with pytest.raises(ConfigurationError, match=f"{name} = .* is out of range"):
            _u2(3, 1000, **{name: value})


@pytest.mark.parametrize("value", [1, 3, 96, -2, True, 2.0, "64"])
def test_an_invalid_block_size_is_refused_in_one_line(value):
    with pytest.raises(ConfigurationError, match="conv_block") as err:
        _u2(3, 1000, conv_block=value)
    assert "\n" not in str(err.value)


def test_a_block_size_that_leaves_no_far_part_is_refused():
    with pytest.raises(ConfigurationError, match="conv_block = 1024 leaves no ages for the FFT"):
        _u2(3, 1000, conv_block=1024)
