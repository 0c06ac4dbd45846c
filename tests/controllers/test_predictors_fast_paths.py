"""The small-problem shortcuts of U1 and U2 agree with the NumPy path they replace.

Oracle: the same controller with both shortcuts switched off, i.e. the separate NumPy
products of ``step`` and ``predict`` that large problems still use (and that
``test_predictors_reference.py`` checks against the independent slow reference at
n = 3, m = 2, where the float step does not apply). The shortcuts are the stacked tables
(``_stacked``: u_k and the prediction from the same two products), the step on Python
floats (``_floats``) and the transposed copy of small window-sum tables
(``SlidingSum.flat_t``). Driven by random states and random switching, every u_k and
prediction must agree to 1e-12 relative, in both discretisations, with and without dwell
knowledge, and in both history alignments.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import reference as ref

from controllers import AveragePredictor, AveragingPredictor

H = 0.05
N = 40
TAU_D = 25 * H          # n_d < N: tau < D_c, where the shortcuts apply
STEPS = 400
RTOL = 1e-12


def _controllers(law, n, m, **options):
    rng = np.random.default_rng(n * 10 + m)
    A, B, K = ref.random_system(rng, p=3, n=n, m=m)
    if law == "U1":
        A_bar = A[0] + 0.05 * rng.normal(size=A[0].shape)
        return [AveragePredictor(A, B, A_bar, B[0], K[0], **options) for _ in range(3)]
    return [AveragingPredictor(A, B, K, **options) for _ in range(3)]


CASES = list(itertools.product(["U1", "U2"], [(2, 1), (3, 1), (2, 2)], ["exact", "compat"],
                               [True, False], ["own", "published"]))


@pytest.mark.parametrize(("law", "sizes", "discretization", "use_dwell", "history"), CASES)
def test_shortcuts_agree_with_the_numpy_path(law, sizes, discretization, use_dwell, history):
    n, m = sizes
    floats, stacked, numpy_path = _controllers(
        law, n, m, delay=N * H, h=H, tau_d=TAU_D, use_dwell_time=use_dwell,
        discretization=discretization, history=history,
        true_delay=(N + 3) * H if history == "published" else None)
    assert floats._floats is not None and stacked._stacked is not None
    stacked._floats = None
    numpy_path._stacked = numpy_path._floats = None
    for S in numpy_path._tail_sums + numpy_path._seven_sums:
        S.flat_t = None                         # window sums as matrix @ vector
    rng = np.random.default_rng(7)
    u_history = rng.normal(size=m)
    sigmas = ref.random_modes(rng, 3, STEPS, 1, 60)
    for ctrl in (floats, stacked, numpy_path):
        ctrl.reset(0.0, u_history=u_history)
    out = {id(c): ([], []) for c in (floats, stacked, numpy_path)}
    for k in range(STEPS):
        x = rng.normal(size=n)
        for ctrl in (floats, stacked, numpy_path):
            u = ctrl(k * H, x, int(sigmas[k]))
            out[id(ctrl)][0].append(u)
            out[id(ctrl)][1].append(ctrl.prediction)
    want_u, want_p = (np.array(v) for v in out[id(numpy_path)])
    for ctrl in (floats, stacked):
        got_u, got_p = (np.array(v) for v in out[id(ctrl)])
        for got, want in ((got_u, want_u), (got_p, want_p)):
            scale = np.max(np.abs(want))
            assert np.max(np.abs(got - want)) <= RTOL * scale


@pytest.mark.parametrize(("law", "sizes", "discretization", "history"),
                         list(itertools.product(["U1", "U2"], [(2, 1), (3, 1), (2, 2)],
                                                ["exact", "compat"], ["own", "published"])))
def test_shortcuts_at_tau_equal_to_the_delay_agree_with_the_projected_path(
        law, sizes, discretization, history):
    """With D_c <= tau_d, n_tau is N for the first (tau_d - D_c) / h steps after each switch
    (here 360 of them): u_k = M(N) X_t and P = X_t, which the NumPy path steps through (7)
    projected by M(N) (``_full``). The float step keeps the (7) sum there as a running float sum
    (``_sliding_tables``: exact discretisation, shift >= 0; the published history here is
    3 steps behind, shift = +3), refreshed every ``refresh_steps``. Over 400 steps of
    switches and 1,000 without, every u_k and prediction agrees with the NumPy path to
    1e-12, and the running update, not the full sum, made most steps at n_tau = N."""
    n, m, h = *sizes, 0.01
    floats, numpy_path = _controllers(
        law, n, m, delay=N * h, h=h, tau_d=10 * N * h, discretization=discretization,
        history=history, true_delay=(N + 3) * h if history == "published" else None)[:2]
    assert floats._floats is not None and numpy_path._full is not None
    sliding = floats._sliding
    assert (sliding is not None) == (discretization == "exact")
    numpy_path._stacked = numpy_path._floats = None
    rng = np.random.default_rng(5)
    u_history = rng.normal(size=m)
    sigmas = np.concatenate([ref.random_modes(rng, 3, 400, 1, 60), np.full(1000, 2)])
    got, want, ages = [], [], []
    for ctrl, out in ((floats, got), (numpy_path, want)):
        ctrl.reset(0.0, u_history=u_history)
        states = np.random.default_rng(9)
        for k in range(len(sigmas)):
            u = ctrl(k * h, states.normal(size=n), int(sigmas[k]))
            out.append(np.concatenate([u, ctrl.prediction]))
            if ctrl is floats and floats._n_tau == N:
                ages.append(floats._S_age)
    got, want = np.array(got), np.array(want)
    assert np.max(np.abs(got - want)) <= RTOL * np.max(np.abs(want))
    if sliding is not None:
        assert sum(age > 0 for age in ages) > 0.9 * len(ages) and max(ages) == sliding[2]


def _against_the_numpy_path(floats, numpy_path, sigmas, steps, u_history):
    """Step both controllers with the same random states: the largest difference of
    (u_k, P) relative to the NumPy path's largest value, and for each running sum of the
    float path (U1: ``_window_state``; the exact predictor: its three
    ``_window_states``) its age at each step that summed it (the state's last entry)."""
    n = floats.n_states
    got, want = [], []
    ages: dict[int, list[int]] = {}
    for ctrl, out in ((floats, got), (numpy_path, want)):
        ctrl.reset(0.0, u_history=u_history)
        states = np.random.default_rng(9)
        for k in range(steps):
            u = ctrl(k * floats.h, states.normal(size=n), int(sigmas[k]))
            out.append(np.concatenate([u, ctrl.prediction]))
            if ctrl is not floats:
                continue
            running = getattr(floats, "_window_states", None) or [floats._window_state]
            for part, state in enumerate(running):
                if state is not None and state[0] == k:
                    ages.setdefault(part, []).append(state[-1])
    got, want = np.array(got), np.array(want)
    return np.max(np.abs(got - want)) / np.max(np.abs(want)), ages


@pytest.mark.parametrize(("sizes", "use_dwell", "history"),
                         list(itertools.product([(2, 1), (3, 1), (2, 2)], [True, False],
                                                ["own", "published"])))
def test_running_window_sum_of_u1_agrees_with_the_numpy_path(sizes, use_dwell, history):
    """U1's float step sums its window in Horner form (``_horner_tables``): here with a
    refresh every N = 40 steps (the powers known), over 500 steps of switches both
    closer and further apart than tau_d (the window grows inside a dwell window and
    slides after it), then 1,000 without a switch; every u_k and prediction against the
    NumPy path to 1e-12, and the running update, not the full sum, made most steps."""
    from controllers import _small_step

    n, m, h = *sizes, 0.01
    floats, numpy_path = _controllers(
        "U1", n, m, delay=N * h, h=h, tau_d=25 * h, use_dwell_time=use_dwell,
        history=history, true_delay=(N + 3) * h if history == "published" else None)[:2]
    horner = floats._floats[-1]
    assert horner is not None and _small_step.MIN_REFRESH <= horner[2] <= 512
    numpy_path._stacked = numpy_path._floats = None
    rng = np.random.default_rng(5)
    u_history = rng.normal(size=m)
    sigmas = ref.random_modes(rng, 3, 500, 1, 80)
    sigmas = np.concatenate([sigmas, np.full(1000, sigmas[-1] % 3 + 1)])   # then no switch
    error, ages = _against_the_numpy_path(floats, numpy_path, sigmas, 1500, u_history)
    assert error <= RTOL
    ages = ages[0]
    assert sum(age > 0 for age in ages) > 0.9 * len(ages) and max(ages) == horner[2]


def test_running_window_sum_only_where_it_pays_and_is_accurate():
    """Not for U2 (p sums), the compat scheme, a history ahead of the plant (shift < 0),
    or a plant whose powers grow fast (no refresh interval of MIN_REFRESH steps)."""
    from controllers import _small_step

    def horner(law, h=0.01, **options):
        ctrl = _controllers(law, 2, 1, delay=N * h, h=h, tau_d=25 * h, **options)[0]
        return ctrl._floats[-1]

    assert horner("U1") is not None
    assert horner("U2") is None
    assert horner("U1", discretization="compat") is None
    assert horner("U1", history="published", true_delay=(N - 3) * 0.01) is None
    assert horner("U1", history="published", true_delay=(N + 3) * 0.01) is not None
    assert horner("U1", h=0.05) is None        # ||E^r|| > GROWTH before r = MIN_REFRESH
    def table(E, q=600):
        return np.stack([np.linalg.matrix_power(E, j) for j in range(q + 1)])

    refresh = _small_step.refresh_steps
    assert refresh([table(np.eye(2) * 0.9)]) == _small_step.REFRESH
    assert refresh([table(np.eye(2) * 0.9, 100)]) == 100      # only the powers known
    # growth, in the Frobenius norm: sqrt(2) 1.01^104 <= 4 < sqrt(2) 1.01^105
    assert refresh([table(np.eye(2) * 1.01, 120)]) == 104
    assert refresh([table(np.eye(2)), table(np.eye(2) * 1.5, 3)]) == 2
    # drift: ||E^N||_F = sqrt(2) 1.002^1000 = 10.45 allows 1000 / 10.45 steps, where
    # growth alone would allow 512
    assert refresh([table(np.eye(2) * 1.002, 1000)]) == int(1000 / (2**0.5 * 1.002**1000))
    assert refresh([table(np.eye(2) * 1.01)]) == 1           # 1000 / ||E^600|| < 2
    # a norm, not an entry: [[1, 3.9], [0, 1]] has entries <= 4 but norm > 4
    assert refresh([table(np.array([[1.0, 3.9], [0.0, 1.0]]))]) == 0


def test_horner_window_is_the_numpy_step():
    """The generated update against NumPy, and with the gain its output [K P; P], P = R X
    + H', equals that of :func:`affine` bit for bit (the same sums in the same order)."""
    import pickle

    from controllers._tables import affine, horner_window

    rng = np.random.default_rng(2)
    for n, m in ((2, 1), (3, 1), (2, 2)):
        E, G, C, K = (rng.normal(size=s) for s in ((n, n), (n, m), (n, m), (m, n)))
        R = rng.normal(size=(n, n))
        H, a, b, X = (rng.normal(size=s) for s in (n, m, m, n))
        f = horner_window(n, m)
        T = tuple(np.concatenate([E.ravel(), G.ravel(), -C.ravel(), K.ravel()]).tolist())
        Hn, y = f(T, H.tolist(), a.tolist(), b.tolist(), R.ravel().tolist(), X.tolist())
        want = E @ H + G @ a - C @ b
        assert np.allclose(Hn, want, rtol=1e-14, atol=1e-14)
        P = R @ X + want
        assert np.allclose(y, np.concatenate([K @ P, P]), rtol=1e-14, atol=1e-14)
        P = affine(n, n)(R.ravel().tolist(), X.tolist(), Hn)
        assert y == affine(m, n)(K.ravel().tolist(), P, [0.0] * m) + P
        assert pickle.loads(pickle.dumps(f)) is f
        plain = horner_window(n, m, gain=False)
        Hp, same = plain(T[:n * (n + 2 * m)], H.tolist(), a.tolist(), b.tolist())
        assert Hp == Hn and same is Hp and pickle.loads(pickle.dumps(plain)) is plain


def test_two_segments_is_the_numpy_step():
    import pickle

    from controllers._tables import two_segments

    rng = np.random.default_rng(6)
    for n, m in ((2, 1), (3, 1), (2, 2)):
        C, E, G, R1, R2, K = (rng.normal(size=s) for s in ((n, m), (n, n), (n, m), (n, n),
                                                          (n, n), (m, n)))
        H1, H2, a, b, X = (rng.normal(size=s) for s in (n, n, m, m, n))
        f = two_segments(n, m)
        T = np.concatenate([E.ravel(), G.ravel(), np.zeros(n * m)]).tolist()
        g, h, y = f(C.ravel().tolist(), b.tolist(), H1.tolist(), T, H2.tolist(), a.tolist(),
                    R1.ravel().tolist(), X.tolist(), R2.ravel().tolist(), K.ravel().tolist())
        P = R2 @ (R1 @ X + H1 - C @ b) + E @ H2 + G @ a
        for got, want in ((g, H1 - C @ b), (h, E @ H2 + G @ a), (y, np.concatenate([K @ P, P]))):
            assert np.allclose(got, want, rtol=1e-13, atol=1e-13)
        assert pickle.loads(pickle.dumps(f)) is f


def test_a_pickled_exact_predictor_continues_exactly():
    """Its running tables hold generated functions (found again by name)."""
    import pickle

    from controllers import ExactPredictor

    rng = np.random.default_rng(8)
    A, B, K = ref.random_system(rng, p=3, n=2, m=1)
    sigmas = ref.random_modes(rng, 3, STEPS + N + 2, N + 5, 2 * N)
    ctrl = ExactPredictor(A, B, K, delay=N * 0.01, h=0.01,
                          signal=ref.signal_from_steps(sigmas, 0.01))
    assert ctrl._floats[-1] is not None
    states = rng.normal(size=(STEPS, 2))
    ctrl.reset(0.0)
    for k in range(STEPS // 2):
        ctrl(k * 0.01, states[k], int(sigmas[k]))
    twin = pickle.loads(pickle.dumps(ctrl))
    for k in range(STEPS // 2, STEPS):
        x, sigma = states[k], int(sigmas[k])
        assert ctrl(k * 0.01, x, sigma).tobytes() == twin(k * 0.01, x, sigma).tobytes()
        assert ctrl.prediction.tobytes() == twin.prediction.tobytes()


def test_no_float_step_above_the_size_limit():
    ctrl, *_ = _controllers("U2", 3, 2, delay=N * H, h=H, tau_d=TAU_D)
    assert ctrl._stacked is not None and ctrl._floats is None


@pytest.mark.parametrize("sums", ["direct", "running"])
@pytest.mark.parametrize(("sizes", "discretization", "history"),
                         list(itertools.product([(2, 1), (3, 1), (2, 2)], ["exact", "compat"],
                                                ["own", "published"])))
def test_exact_float_step_agrees_with_the_numpy_path(monkeypatch, sizes, discretization,
                                                     history, sums):
    from controllers import ExactPredictor, _tables

    monkeypatch.setattr(_tables.SlidingSum, "direct_size", 10**12 if sums == "direct" else 0)
    n, m = sizes
    rng = np.random.default_rng(3)
    A, B, K = ref.random_system(rng, p=3, n=n, m=m)
    sigmas = ref.random_modes(rng, 3, STEPS + N + 2, 1, 30)
    signal = ref.signal_from_steps(sigmas, H)
    floats, numpy_path = (ExactPredictor(
        A, B, K, delay=N * H, h=H, signal=signal, discretization=discretization,
        history=history, true_delay=(N + 3) * H if history == "published" else None)
        for _ in range(2))
    assert floats._floats is not None
    numpy_path._floats = None
    for S in numpy_path._first_sums + numpy_path._last_sums:
        S.flat_t = None                         # window sums as matrix @ vector
    u_history = rng.normal(size=m)
    got, want = [], []
    for ctrl, out in ((floats, got), (numpy_path, want)):
        ctrl.reset(0.0, u_history=u_history)
        states = np.random.default_rng(11)
        for k in range(STEPS):
            u = ctrl(k * H, states.normal(size=n), int(sigmas[k]))
            out.append(np.concatenate([u, ctrl.prediction]))
    got, want = np.array(got), np.array(want)
    assert np.max(np.abs(got - want)) <= RTOL * np.max(np.abs(want))


@pytest.mark.parametrize(("sizes", "history"),
                         list(itertools.product([(2, 1), (3, 1), (2, 2)], ["own", "published"])))
def test_running_segment_sums_of_the_exact_predictor_agree_with_the_numpy_path(sizes,
                                                                                 history):
    """The exact predictor's three running window sums (``_running_sums``: the only
    segment slides, the first of several loses a term, the last gains one), refreshed
    every N = 40 steps, over switches closer than D_c (three or more segments, the sums
    restart often), then further apart (two segments for most steps), then none (one
    segment); u_k and P against the NumPy path to 1e-12, and each of the three sums
    moved on by its running update at most of the steps that used it, not summed afresh."""
    from controllers import ExactPredictor

    n, m, h = *sizes, 0.01
    rng = np.random.default_rng(3)
    A, B, K = ref.random_system(rng, p=3, n=n, m=m)
    sigmas = np.concatenate([ref.random_modes(rng, 3, 600, 1, 70),
                             ref.random_modes(rng, 3, 800, N + 20, 3 * N)])
    sigmas = np.concatenate([sigmas, np.full(1000 + N, sigmas[-1] % 3 + 1)])
    signal = ref.signal_from_steps(sigmas, h)
    floats, numpy_path = (ExactPredictor(
        A, B, K, delay=N * h, h=h, signal=signal, history=history,
        true_delay=(N + 3) * h if history == "published" else None) for _ in range(2))
    running = floats._floats[-1]
    assert running is not None and all(t is not None for t in running.slide_tables)
    assert running.refresh == [N] * 3           # the powers known, E^0 .. E^N
    assert running.refresh_several == N
    numpy_path._floats = None
    u_history = rng.normal(size=m)
    error, ages = _against_the_numpy_path(floats, numpy_path, sigmas, 2400, u_history)
    assert error <= RTOL
    assert sorted(ages) == [0, 1, 2]
    for part, seen in ages.items():
        assert sum(age > 0 for age in seen) > 0.8 * len(seen) > 0.1 * 2400, part
        assert max(seen) <= N
    assert max(ages[0]) == N                    # refreshed when due


def test_running_sums_of_the_exact_predictor_only_where_they_apply():
    """None for the compat scheme or a history ahead of the plant (shift < 0); per mode,
    none for a mode whose powers grow too fast for MIN_REFRESH steps."""
    from scipy.signal import place_poles

    from controllers import ExactPredictor

    rng = np.random.default_rng(3)
    A, B, K = ref.random_system(rng, p=3, n=2, m=1)
    signal = ref.signal_from_steps(ref.random_modes(rng, 3, 200, 1, 70), 0.01)

    def running(A=A, K=K, **options):
        return ExactPredictor(A, B, K, delay=N * 0.01, h=0.01, signal=signal,
                              **options)._floats[-1]

    assert running() is not None
    assert running(discretization="compat") is None
    assert running(history="published", true_delay=(N - 3) * 0.01) is None
    assert running(history="published", true_delay=(N + 3) * 0.01) is not None
    fast, K_fast = A.copy(), K.copy()
    fast[1] += 60.0 * np.eye(2)                 # e^(0.6 r) passes GROWTH within 3 steps
    K_fast[1] = -place_poles(fast[1], B[1], [-1.0, -2.0]).gain_matrix
    parts = running(fast, K_fast)
    assert parts.slide_tables[1] is None and parts.extend[1] is None and parts.leaving[1] is None
    assert parts.slide_tables[0] is not None and parts.refresh[1] < 32
    assert parts.refresh_several == 0           # several segments: every mode's powers


def _run_from(ctrl, k0, states, sigmas):
    """(u, prediction) bytes of the calls k0.. of ``ctrl``."""
    return [(ctrl(k * H, states[k], int(sigmas[k])).tobytes(), ctrl.prediction.tobytes())
            for k in range(k0, len(states))]


@pytest.mark.parametrize(("law", "sizes"), [("U1", (2, 1)), ("U2", (2, 1)), ("U1", (2, 2)),
                                            ("U2", (3, 2))])
def test_a_pickled_controller_continues_exactly(law, sizes):
    """The float path's input history stores through a memoryview, which does not pickle,
    and its unrolled products are generated functions: a controller pickled (or
    deep-copied) mid-run rebuilds both and continues bit for bit, and so after a reset
    (whose writes must reach the buffer the window reads); (3, 2) is past the float path."""
    import copy
    import pickle

    n, m = sizes
    ctrl = _controllers(law, n, m, delay=N * H, h=H, tau_d=TAU_D, use_dwell_time=True)[0]
    assert (ctrl._floats is not None) == (n * (n + m) <= 12)
    rng = np.random.default_rng(3)
    sigmas = ref.random_modes(rng, 3, STEPS, 1, 60)
    states = rng.normal(size=(STEPS, n))
    u_history = rng.normal(size=m)
    ctrl.reset(0.0, u_history=u_history)
    _run_from(ctrl, 0, states[:STEPS // 2], sigmas)
    twins = [pickle.loads(pickle.dumps(ctrl)), copy.deepcopy(ctrl)]
    want = _run_from(ctrl, STEPS // 2, states, sigmas)
    for twin in twins:
        assert _run_from(twin, STEPS // 2, states, sigmas) == want
    ctrl.reset(0.0, u_history=u_history)
    want = _run_from(ctrl, 0, states, sigmas)
    for twin in twins:
        twin.reset(0.0, u_history=u_history)
        assert _run_from(twin, 0, states, sigmas) == want


def test_a_controller_pickled_here_runs_the_same_in_a_fresh_process(tmp_path):
    """Unpickling resolves the generated products by name in a process that never made
    them (``controllers._tables.__getattr__``)."""
    import pickle
    import subprocess
    import sys

    ctrl = _controllers("U2", 2, 1, delay=N * H, h=H, tau_d=TAU_D, use_dwell_time=True)[0]
    rng = np.random.default_rng(4)
    sigmas = [int(s) for s in ref.random_modes(rng, 3, STEPS, 1, 60)]
    states = rng.normal(size=(STEPS, 2))
    ctrl.reset(0.0)
    _run_from(ctrl, 0, states[:100], sigmas)
    (tmp_path / "ctrl.pkl").write_bytes(pickle.dumps((ctrl, states, sigmas)))
    want = _run_from(ctrl, 100, states, sigmas)
    blob = str(tmp_path / "ctrl.pkl")
    script = ("import pickle, sys\n"
              f"ctrl, states, sigmas = pickle.loads(open({blob!r}, 'rb').read())\n"
              "out = [(ctrl(k * ctrl.h, states[k], sigmas[k]).tobytes(), ctrl.prediction.tobytes())"
              f" for k in range(100, {STEPS})]\n"
              "sys.stdout.buffer.write(pickle.dumps(out))\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr.decode()
    assert pickle.loads(proc.stdout) == want
