"""The exact predictor feedback (18): it looks ahead in the true switching signal.

Not implementable when the future modes are unknown (the point of U1 and U2), but the
benchmark the paper compares them with. The formulas, both discretisations and both
history alignments are those of ``docs/architecture.md`` ("Exact (18)").
"""

from __future__ import annotations

import copy
from bisect import bisect_right
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from controllers import _checks
from controllers._small_step import FLOAT_ENTRIES, FLOAT_SIZE, MIN_REFRESH, refresh_steps
from controllers._tables import (
    InputHistory,
    MatrixPowers,
    SlidingSum,
    affine,
    column_powers,
    flat_reversed,
    horner_window,
    two_segments,
)
from controllers.base import Controller
from controllers.protocol import ControllerInputs
from swdelay.constants import DISCRETIZATIONS, HISTORIES
from swdelay.errors import ConfigurationError
from swdelay.linalg import zoh
from swdelay.validation import Problems

__all__ = ["ExactPredictor"]


class _RunningSums(NamedTuple):
    """The tables of the float step's running window sums
    (:meth:`ExactPredictor._running_sums`); per mode, None where it has none."""

    #: ``(T, H, u_in, u_out, R, X) -> (H', [K P; P])``, H' = E H + G u_in - C u_out and
    #: P = R X + H' on floats: the only segment slides, and u_k and the prediction
    slide: Callable
    #: ``(T, H, u_in, u_out) -> (H', H')``: the same H' alone
    window: Callable
    #: ``(C, u, H) -> H - C u`` on floats
    remove: Callable
    #: the step of a horizon of two segments, both sums moved on
    #: (:func:`controllers._tables.two_segments`)
    two: Callable
    #: per mode i, per gain mode g: T = (E_i, G_i, -E_i^N G_i, K_g) row-major
    slide_tables: list
    #: per mode, T = (E, G, 0): the last segment gains a term
    extend: list
    #: per mode, E^q G for q = 0 .. N row-major: the term the first segment loses
    leaving: list
    #: per mode, the steps between two full sums of the only segment's sum
    refresh: list
    #: the same for the first and last of several segments (0: always in full)
    refresh_several: int
    #: m zeros (nothing leaves the last segment)
    zeros: list


class ExactPredictor(Controller):
    """The (inapplicable) exact predictor feedback U_exact = K_{sigma(t+D_c)} P(t), eq (18).

    P(t) = x(t + D_c) of eq (P1(t)), computed by walking the true future modes given by
    ``signal`` over [t, t + D_c]: one constant-mode segment at a time,
    P <- E_m^L P + sum over the segment's inputs (a contiguous slice product).

    Parameters
    ----------
    A, B : array_like, shapes (p, n, n) and (p, n, m)
        The plant's modes (1).
    K : array_like, shape (p, m, n)
        Gains with A_i + B_i K_i Hurwitz.
    delay, h, discretization, history, true_delay
        As in :class:`AveragePredictor`. The gain is K_{sigma(t_k + D_c)} ("exact") or
        K_{sigma(t_{k+N+1})} ("compat", one step later, as the published script does).
    signal : object
        Any object with ndarray attributes ``instants`` (ascending, on the grid, the
        first one <= t0) and ``modes`` (1-based), e.g.
        :class:`orchestrator.signals.SwitchingSignal`. The sigma passed to each call
        must agree with it.

    Notes
    -----
    :attr:`tau` is always 0 (this law needs no dwell-time logic). Step cost, for r
    switches in the horizon: O(r n^2 log2 N + n m); the first and last segment sums are
    kept running (:class:`controllers._tables.SlidingSum`, full refresh every 512 steps;
    on the float path of the smallest problems all three kinds of window sum,
    :meth:`_running_sums`), an interior segment is summed once, O(L n m), when a switch
    enters the horizon, and
    the product of the segment transitions costs O(n^2 log2 N) per segment. Memory (bytes):
    8 p (N + 1) n m for the input-coefficient tables plus the power tables and the ring
    buffer as in :class:`AveragePredictor`.
    """

    name = "exact"
    needs_signal = True
    histories = HISTORIES
    discretizations = DISCRETIZATIONS

    def __init__(self, A, B, K, *, delay, h, signal, discretization="exact", history="own",
                 true_delay=None):
        A, B = _checks.modes(A, B)
        p, n, m = B.shape
        problems = Problems()
        K = _checks.gains(problems, K, p, m, n)
        h, N, _, shift = _checks.common_options(problems, h, delay, None, False, discretization,
                                          history, true_delay)
        instants, modes = self._check_signal(problems, signal, p)
        _checks.mode_gains(problems, A, B, K)
        problems.raise_if_any()
        self._K = K
        self._e = 1 if discretization == "exact" else 0
        self._instants, self._modes = instants, modes
        params = {"A": A, "B": B, "K": K, "discretization": discretization,
                  "history": history,
                  "true_delay": None if true_delay is None else float(true_delay),
                  "signal": {"instants": instants.tolist(), "modes": modes.tolist()}}
        self._E, self._cols, self._powers = [], [], []
        for i in range(p):
            E_i, Gam_i = zoh(A[i], B[i], h)
            G_i = Gam_i if self._e else h * B[i]
            self._E.append(E_i)
            self._cols.append(flat_reversed(column_powers(G_i, E_i, N + 1)))
            self._powers.append(MatrixPowers(E_i, N))
        self._floats = self._float_tables(n, m, p, N, shift)
        self._new_state(m, N, shift)
        super().__init__(n_states=n, n_inputs=m, n_modes=p, h=h, delay_steps=N,
                         parameters=params)

    def _new_state(self, m, N, shift):
        """What a run changes, on top of the read-only tables: the input history and
        the first- and last-segment sliding sums of each mode."""
        self._first_sums = [SlidingSum(E, C, m) for E, C in zip(self._E, self._cols)]
        self._last_sums = [SlidingSum(E, C, m) for E, C in zip(self._E, self._cols)]
        self._hist = InputHistory(m, N, shift, reads_k=self._e == 0)
        if self._floats is not None:
            self._hist.use_floats()

    def with_signal(self, signal) -> ExactPredictor:
        """The same exact predictor looking ahead in another switching signal.

        The tables depend on the modes, the gains and the grid, not on the signal, so the
        new predictor shares them (they are read-only) and gets its own input history
        and sums; it is reset. A batch worker's cached design
        (:class:`orchestrator.batch.runner.Design`) makes one per Monte Carlo sample this
        way, without building the tables again (about 8 ms at the paper's sizes). Its
        numbers are those of a predictor built for ``signal``.

        Raises
        ------
        ConfigurationError
            For a signal the constructor refuses.
        """
        problems = Problems()
        instants, modes = self._check_signal(problems, signal, self.n_modes)
        problems.raise_if_any()
        twin = copy.copy(self)
        twin._instants, twin._modes = instants, modes
        twin._parameters = {**self._parameters, "signal": {"instants": instants.tolist(),
                                                           "modes": modes.tolist()}}
        twin._new_state(self.n_inputs, self._N, self._hist.shift)
        twin.reset()
        return twin

    @classmethod
    def from_inputs(cls, inputs: ControllerInputs) -> ExactPredictor:
        """The exact predictor looking ahead in ``inputs.signal``."""
        return cls(inputs.A, inputs.B, inputs.K, signal=inputs.signal, delay=inputs.delay,
                   h=inputs.h, discretization=inputs.discretization,
                   history=inputs.history, true_delay=inputs.true_delay)

    def _float_tables(self, n, m, p, N, shift):
        """The power tables E_i^q and the gains as tuples of Python floats, or None.

        For the smallest problems (``n (n + m) <= FLOAT_SIZE``, at most
        ``FLOAT_ENTRIES`` numbers) the segment transitions and u = K P run on Python
        floats (:func:`controllers._tables.affine`, rows summed left to right as in the
        NumPy products); the window sums are running sums where
        :meth:`_running_sums` applies, else NumPy products.
        """
        # the power tables, and the running sums' leaving columns where they apply
        running = self._e == 1 and shift >= 0
        entries = p * (N + 1) * (n * n + (n * m if running else 0))
        if (n * (n + m) > FLOAT_SIZE or entries > FLOAT_ENTRIES
                or any(pw.table is None for pw in self._powers)):
            return None
        powers = [[tuple(t) for t in pw.table.reshape(N + 1, -1).tolist()]
                  for pw in self._powers]
        gains = [tuple(K_i.ravel().tolist()) for K_i in self._K]
        return (powers, gains, affine(n, n), affine(m, n), [0.0] * m,
                self._running_sums(n, m, N, shift))

    def _running_sums(self, n, m, N, shift):
        """The tables of the float step's running window sums, or None.

        Each segment of the horizon adds a window sum ``H = sum_{j=ja}^{jb} E_i^(jb - j)
        G_i u_j`` to the prediction (18). From one step to the next, each of the three
        kinds of window moves by one term at one end or both, so H can be moved on in a
        few float operations instead of a product over up to N terms and its NumPy calls:

        - the horizon's only segment (no switch in it) slides: ``H <- E_i H + G_i u_jb -
          E_i^N G_i u_(ja-1)`` (:func:`controllers._tables.horner_window`);
        - the first of several segments ends at the next switch and loses its oldest
          term: ``H <- H - E_i^(jb - ja + 1) G_i u_(ja-1)``;
        - the last one starts at the last switch and gains a term: ``H <- E_i H + G_i
          u_jb``.

        A sum is taken afresh from the history whenever the step before did not sum the
        same window one term back (a switch entered or left the horizon, the first call),
        and at the latest every :func:`controllers._small_step.refresh_steps` steps: of
        its own mode's powers for the only segment, of every mode's for the first and
        last of several, whose sums enter the prediction through the other segments'
        powers too (with each mode's own interval, one unstable system with N = 1500
        drifted to 1.03e-12 of max |u| from the NumPy path; with every mode's, 4.2e-13).
        Only for the exact discretisation with ``shift >= 0``, where every input of these
        windows is final when step k runs, and only for the modes whose interval is at
        least ``MIN_REFRESH`` (for several segments, the interval of every mode).
        """
        if self._e != 1 or shift < 0:
            return None
        slide, extend, leaving, refresh = [], [], [], []
        gains = [K_g.ravel().tolist() for K_g in self._K]
        for E_i, C, pw in zip(self._E, self._cols, self._powers):
            r = refresh_steps([pw.table])
            refresh.append(r)
            if r < MIN_REFRESH:
                slide.append(None)
                extend.append(None)
                leaving.append(None)
                continue
            # C holds E^q G for q = N .. 0, left to right, m columns each
            E, G = E_i.ravel().tolist(), C[:, N * m:].ravel().tolist()
            sliding = E + G + (-C[:, :m]).ravel().tolist()
            slide.append([tuple(sliding + K_g) for K_g in gains])
            extend.append(tuple(E + G + [0.0] * (n * m)))
            blocks = C.reshape(n, N + 1, m)[:, ::-1].transpose(1, 0, 2)
            leaving.append([tuple(b) for b in blocks.reshape(N + 1, n * m).tolist()])
        if all(t is None for t in slide):
            return None
        # the first or last of several sums enters P through the other segments' powers
        several = refresh_steps([pw.table for pw in self._powers])
        return _RunningSums(horner_window(n, m), horner_window(n, m, gain=False),
                            affine(n, m, subtract=True), two_segments(n, m), slide, extend,
                            leaving, refresh, several if several >= MIN_REFRESH else 0,
                            [0.0] * m)

    def _sum_floats(self, part, k, i, ja, jb, jf):
        """The window sum ``sum_{j=ja}^{jb} E_i^(jb - j) G_i u_j`` of mode i + 1 at step k
        (a list of n floats) for ``part`` 0 (the horizon's only segment, in full: its
        running update is :meth:`_one_segment_floats`'), 1 (the first of several) or 2
        (the last of several), inputs final up to jf: moved on from the sum of step
        k - 1 as :meth:`_running_sums` describes where that applies, else in full (the
        segment's :class:`controllers._tables.SlidingSum`)."""
        run, st, hist = self._floats[5], self._window_states[part], self._hist
        if (part and run is not None and run.slide_tables[i] is not None and st is not None
                and st[0] == k - 1 and st[1] == i and st[5] < run.refresh_several
                and st[2] == ja - (part == 1) and st[3] == jb - (part == 2)):
            if part == 1:
                H = run.remove(run.leaving[i][jb - ja + 1], hist.value_floats(ja - 1), st[4])
            else:
                H, _ = run.window(run.extend[i], st[4], hist.value_floats(jb), run.zeros)
            self._window_states[part] = (k, i, ja, jb, H, st[5] + 1)
            return H
        sums = self._last_sums if part == 2 else self._first_sums
        H = sums[i].value(k, ja, jb, jf, hist).tolist()
        self._window_states[part] = (k, i, ja, jb, H, 0)
        return H

    @property
    def nbytes(self) -> int:
        """Bytes held by the precomputed tables and the ring buffer."""
        return (sum(C.nbytes for C in self._cols) + sum(pw.nbytes for pw in self._powers)
                + self._hist.nbytes)

    @staticmethod
    def _check_signal(problems, signal, p):
        try:
            instants = np.asarray(signal.instants, dtype=float).reshape(-1)
            modes = np.asarray(signal.modes).reshape(-1)
        except (AttributeError, TypeError, ValueError):
            problems.add(f"signal: expected an object with arrays 'instants' and 'modes', "
                         f"got {signal!r}")
            return None, None
        if instants.size == 0 or instants.size != modes.size:
            problems.add(f"signal: {instants.size} instants and {modes.size} modes; expected "
                         "the same positive number")
            return None, None
        if not np.all(np.isfinite(instants)) or np.any(np.diff(instants) <= 0):
            problems.add("signal.instants: expected finite, strictly increasing times")
        if not np.all(np.asarray(modes, dtype=float) % 1 == 0) \
                or modes.min() < 1 or modes.max() > p:
            problems.add(f"signal.modes: expected integers in 1..{p}, got values from "
                         f"{modes.min()} to {modes.max()}")
        return instants, modes.astype(np.int64)

    def reset_state(self) -> None:
        """Place the signal's switches on the grid of t0; refill the input history."""
        h, t0 = self.h, self._t0
        steps = np.rint((self._instants - t0) / h)
        off = np.abs(self._instants - (t0 + steps * h)) > 1e-6 * h
        if np.any(off):
            raise ConfigurationError(f"signal: switching instant {float(self._instants[off][0])!r} "
                                     f"is not on the grid t0 + k h (t0 = {t0!r}, h = {h!r})")
        if steps[0] > 0:
            raise ConfigurationError(f"signal: first instant {float(self._instants[0])!r} is after "
                                     f"t0 = {t0!r}; the mode at t0 is undefined")
        keep = np.concatenate([[True], np.diff(self._modes) != 0])
        self._sw = steps[keep].astype(np.int64).tolist()
        self._sw_modes = self._modes[keep].tolist()
        self._hist.reset(self._u_hist)
        self._interior = {}
        self._window_states = [None, None, None]
        for S in self._first_sums + self._last_sums:
            S.clear()

    def _mode_at(self, q: int) -> int:
        return self._sw_modes[bisect_right(self._sw, q) - 1]

    def step(self, k, x, sigma):
        """u_k = K_{sigma(t_k + D_c)} P of (18), walking the true modes over the horizon."""
        sw, modes = self._sw, self._sw_modes
        i0 = bisect_right(sw, k) - 1
        if modes[i0] != sigma:
            raise ConfigurationError(
                f"sigma = {sigma} at t = {self._t0 + k * self.h!r} but the signal given to "
                f"ExactPredictor has mode {modes[i0]} there")
        hist, N, e, m = self._hist, self._N, self._e, self.n_inputs
        if hist.lazy:
            hist.begin_step(k)
        i1 = bisect_right(sw, k + N - e, i0)
        if self._floats is not None:
            if i1 == i0 + 1:
                return self._one_segment_floats(k, x, modes[i0] - 1, i1)
            return self._step_floats(k, x, i0, i1)
        bounds = [k, *sw[i0 + 1:i1], k + N]
        P = x
        jf = k - 1 + min(self._hist.shift, 0)
        last = i1 - i0 - 1
        cache = {}
        for seg in range(last + 1):
            a, b = bounds[seg], bounds[seg + 1]
            i = modes[i0 + seg] - 1
            P = self._powers[i].apply(b - a, P)
            ja, jb = a - N, b - N - e
            if seg == 0 or seg == last:
                sums = self._first_sums if seg == 0 else self._last_sums
                P += sums[i].value(k, ja, jb, jf, hist)     # P is a fresh array here
                continue
            key = (a, b)
            value = self._interior.get(key)
            if value is None:
                first = N - (b - a) + e
                value = np.dot(self._cols[i][:, first * m:], hist.window(ja, jb))
            if jb <= jf:
                cache[key] = value
            P += value
        self._interior = cache
        self._P = P
        u = self._K[self._mode_at(k + N + 1 - e) - 1].dot(P)
        hist.end_step(k, u)
        return u

    def _one_segment_floats(self, k, x, i, i1):
        """:meth:`_step_floats` when the horizon is one segment of mode i + 1 (no switch
        in (k, k + N - e]; ``i1`` indexes the next switch): the same operations, without
        the walk. The gain's mode at k + N + 1 - e is that of switch i1 if it falls there.
        Where the segment's window sum continues from step k - 1 (:meth:`_running_sums`),
        it moves on in the same call as P = E_i^N x + H and u_k = K P."""
        powers, gains, transition, gain, zeros, run = self._floats
        hist, N, e, sw = self._hist, self._N, self._e, self._sw
        g = self._sw_modes[i1] if i1 < len(sw) and sw[i1] <= k + N + 1 - e else i + 1
        xs = x if type(x) is list else x.tolist()
        st = self._window_states[0]
        self._interior = {}
        if (run is not None and run.slide_tables[i] is not None and st is not None
                and st[0] == k - 1 and st[1] == i and st[5] < run.refresh[i]):
            # the window k - N .. k - 1 one on from that of step k - 1
            H, y = run.slide(run.slide_tables[i][g - 1], st[4], hist.value_floats(k - 1),
                             hist.value_floats(k - 1 - N), powers[i][N], xs)
            self._window_states[0] = (k, i, k - N, k - 1, H, st[5] + 1)
            m = self.n_inputs
            u, self._P = y[:m], y[m:]
        else:
            S = self._sum_floats(0, k, i, k - N, k - e, k - 1 + min(hist.shift, 0))
            P = self._P = transition(powers[i][N], xs, S)
            u = gain(gains[g - 1], P, zeros)
        hist.end_step(k, u)
        return u

    def _step_floats(self, k, x, i0, i1):
        """:meth:`step` on Python floats (see :meth:`_float_tables`) when the horizon
        holds several segments: switches ``i0 + 1 .. i1 - 1`` fall in (k, k + N - e].
        The first segment ends at switch i0 + 1 and the last starts at switch i1 - 1
        (their sums by :meth:`_sum_floats`); an interior segment's sum is kept from one
        step to the next once its inputs are final. With two segments whose sums both
        continue from step k - 1, the step is one call
        (:func:`controllers._tables.two_segments`). Returns u_k as a list."""
        powers, gains, transition, gain, zeros, run = self._floats
        hist, N, e, sw, modes = self._hist, self._N, self._e, self._sw, self._sw_modes
        jf = k - 1 + min(hist.shift, 0)
        b, i = sw[i0 + 1], modes[i0] - 1
        xs = x if type(x) is list else x.tolist()
        if i1 == i0 + 2 and run is not None:
            first, last, j = self._window_states[1], self._window_states[2], modes[i0 + 1] - 1
            if (first is not None and last is not None and run.extend[i] is not None
                    and run.extend[j] is not None and first[0] == k - 1 == last[0]
                    and first[1] == i and first[3] == b - N - 1
                    and first[5] < run.refresh_several and last[1] == j
                    and last[2] == b - N and last[5] < run.refresh_several):
                # the first window k - N .. b - N - 1 lost u_(k-N-1), the last b - N ..
                # k - 1 gained u_(k-1); the gain's mode at k + N + 1 - e is that of
                # switch i1 if it falls there
                g = modes[i1] if i1 < len(sw) and sw[i1] <= k + N + 1 - e else j + 1
                H1, H2, y = run.two(run.leaving[i][b - k], hist.value_floats(k - N - 1),
                                    first[4], run.extend[j], last[4], hist.value_floats(k - 1),
                                    powers[i][b - k], xs, powers[j][k + N - b], gains[g - 1])
                self._window_states[1] = (k, i, k - N, b - N - 1, H1, first[5] + 1)
                self._window_states[2] = (k, j, b - N, k - 1, H2, last[5] + 1)
                self._interior = {}
                m = self.n_inputs
                u, self._P = y[:m], y[m:]
                hist.end_step(k, u)
                return u
        S = self._sum_floats(1, k, i, k - N, b - N - e, jf)
        P = transition(powers[i][b - k], xs, S)
        cache = {}
        for s in range(i0 + 1, i1 - 1):
            a, b, i = sw[s], sw[s + 1], modes[s] - 1
            key = (a, b)
            S = self._interior.get(key)
            if S is None:
                first = N - (b - a) + e
                S = np.dot(self._cols[i][:, first * self.n_inputs:],
                           hist.window(a - N, b - N - e)).tolist()
            if b - N - e <= jf:
                cache[key] = S
            P = transition(powers[i][b - a], P, S)
        a, i = sw[i1 - 1], modes[i1 - 1] - 1
        S = self._sum_floats(2, k, i, a - N, k - e, jf)
        P = self._P = transition(powers[i][k + N - a], P, S)
        self._interior = cache
        # the gain's mode at k + N + 1 - e: that of switch i1 if it falls there
        g = modes[i1] if i1 < len(sw) and sw[i1] <= k + N + 1 - e else i + 1
        u = gain(gains[g - 1], P, zeros)
        hist.end_step(k, u)
        return u

    @property
    def loop_takes_floats(self) -> bool:
        """True on the small path of Python floats, when the class keeps :meth:`step`,
        :meth:`predict`, :meth:`loop_prediction` and ``loop_call`` (then nothing reads x
        as an array)."""
        return self._floats is not None and self._keeps_float_step(ExactPredictor)

    def loop_prediction(self):
        """P as computed by :meth:`step` (a list of floats on the small path), unless a
        subclass overrides :meth:`predict`."""
        if type(self).predict is ExactPredictor.predict:
            return self._P
        return self.prediction

    def predict(self) -> np.ndarray:
        """P = x(t_k + D_c) of (18), computed by :meth:`step`."""
        return np.array(self._P) if type(self._P) is list else self._P
