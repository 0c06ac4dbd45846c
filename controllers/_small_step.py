"""The small-problem step of the linear predictors (U1, U2, single mode).

:class:`SmallStep` is a part of :class:`controllers.predictors._LinearPredictor` kept in
its own module: for small problems it computes u_k and the prediction together, first
with stacked tables (two NumPy products instead of four), then, for the smallest sizes,
on Python floats, where NumPy's cost per call (about a microsecond) is many times the
arithmetic. The numbers are those of the separate products (agreement ~1e-16 per step,
``tests/controllers/test_predictors_fast_paths.py``).
"""

from __future__ import annotations

import numpy as np

from controllers._tables import SlidingSum, affine, horner_window

#: Largest n (m + n) whose step runs on Python floats (measured: at n = 2, m = 1 a NumPy
#: product of these sizes costs about as much as the whole float step).
FLOAT_SIZE = 12
#: Largest number of table entries kept as Python floats for that (~32 bytes each).
FLOAT_ENTRIES = 400_000
#: Most steps between two full recomputations of a running window sum of the float step
#: (as :class:`controllers._tables.SlidingSum`); fewer by the two bounds of
#: :func:`refresh_steps`; where they leave fewer than ``MIN_REFRESH`` steps the window
#: product stays direct.
REFRESH = SlidingSum.refresh
GROWTH = 4.0
DRIFT_BUDGET = 1000.0
MIN_REFRESH = 32


def refresh_steps(tables) -> int:
    """Steps between two full sums of a running (Horner) window sum, for every power
    table ``E^0 .. E^N`` of ``tables``: the largest r <= min(REFRESH, N) with

    - ``||E^j||_F <= GROWTH`` for j <= r: a rounding error made at one step is
      multiplied by E at each later one until the next full sum;
    - ``r max_j ||E^j||_F <= DRIFT_BUDGET``: each step rounds at about eps |H|, and |H|
      can be ``||E^N||`` times the prediction it enters (P = E^(N - n_tau) X + H, whose
      two terms cancel when E is unstable), so the sum drifts by about r eps ||E^N||
      relative to P (measured 0.07-0.23 r eps ||E^N|| on unstable modes with long
      delays, up to 1.2e-11 of max |u| without this bound).

    With both, U1's running float step differed from the NumPy path by at most 2.6e-13
    of max |u|, |P| on 76 random systems (the direct float step: at most 1.6e-13), and
    by at most 1.2e-13 on oscillatory and unstable ones with N up to 4,000 (direct: at
    most 6e-15); the paper's U1 gets a refresh every 63 steps. The exact predictor's
    running sums (:meth:`controllers.exact.ExactPredictor._running_sums`), on 222 random
    configurations (123 with running sums; one to several segments, both histories,
    unstable modes with N up to 1,500): at most 7.4e-13, in a system where the float
    step with the sums of several segments taken in full differs by 1.0e-12.

    The Frobenius norm bounds the 2-norm from above and costs no SVD.
    """
    steps = REFRESH
    for table in tables:
        norms = np.sqrt(np.einsum("qij,qij->q", table[1:], table[1:]))
        over = np.flatnonzero(norms[:steps] > GROWTH)
        steps = int(over[0]) if over.size else min(steps, len(norms))
        steps = min(steps, int(DRIFT_BUDGET / max(1.0, float(norms.max(initial=0.0)))))
    return steps


class SmallStep:
    """The shortcuts of :class:`controllers.predictors._LinearPredictor` (reads its tables)."""

    def _stacked_tables(self, N, n_top):
        """[M(n_tau); averaged E^(N - n_tau)] and [c; averaged input columns], or None.

        For small problems (the averaged power table and input columns of
        :meth:`predict` exist) u_k and the prediction share their two products:
        ``y = H[n_tau] X_t + W[:, (n_tau + e) m:] window``, u_k = y[:m] and
        P = y[m:]; the c columns are shifted by e blocks so that both parts read the same
        window. The prediction then costs n more rows in the same two calls. At
        tau = D_c (n_tau = N, where D_c <= tau_d) the exact scheme has no window:
        u_k = M(N) X_t and P = X_t, with X_t = E_s^N x_k + S_k from (7).
        """
        if self._pred_direct is None:
            return None
        powers, flat = self._pred_direct
        m = self._M.shape[1]
        H = np.concatenate([self._M, powers[N - np.arange(n_top + 1)]], axis=1)
        W = np.zeros((m + flat.shape[0], flat.shape[1]))
        W[:m, self._e * m:] = self._c[:, :flat.shape[1] - self._e * m]
        W[m:] = flat
        return H, W

    def _float_tables(self, n_top):
        """The small matrices of a step as tuples of Python floats, or None.

        For the smallest problems (``n (m + n) <= FLOAT_SIZE``, tables of at most
        ``FLOAT_ENTRIES`` numbers) everything but the long window product runs on Python
        floats (:func:`controllers._tables.affine`): E_s^{n_tau} of (7), the column of
        the running (7) sum that leaves it, and the stacked [M(n_tau); E^(N - n_tau)].
        The arithmetic is that of the NumPy path, rows summed left to right.
        """
        if self._stacked is None:
            return None
        H, _ = self._stacked
        _, rows, n = H.shape
        m = rows - n
        p = len(self._seven_cols)
        # with the table of U1's running window sum, n (n + 3 m) floats
        running = n * (n + 3 * m) if len(self._tail_sums) == 1 else 0
        entries = (n_top + 1) * (rows * n + p * (n * n + n * m) + running)
        if (n * rows > FLOAT_SIZE or entries > FLOAT_ENTRIES
                or any(pw.table is None for pw in self._seven_powers)):
            return None
        as_rows = [tuple(row) for row in H.reshape(n_top + 1, -1).tolist()]
        powers, leaving = [], []
        for C, pw in zip(self._seven_cols, self._seven_powers):
            powers.append([tuple(t) for t in pw.table.reshape(n_top + 1, -1).tolist()])
            Q = C.shape[1] // m
            blocks = C.reshape(n, Q, m)
            # the column leaving S_k at n_tau: block r = Q - 1 - (n_tau + 1 - e) of (7)
            leaving.append([tuple(blocks[:, Q - 2 - nt + self._e].ravel().tolist())
                            if 0 <= Q - 2 - nt + self._e < Q else None
                            for nt in range(n_top + 1)])
        # the window product as vector @ matrix: with few rows that BLAS call is cheaper
        # than matrix @ vector over the row-major W (1.0 vs 1.8 us at n = 2, D/h = 1000)
        W_t = np.ascontiguousarray(self._stacked[1].T)
        # its rows for each n_tau, sliced once (a slice costs about as much as a product)
        W_parts = [W_t[(nt + self._e) * m:] for nt in range(n_top + 1)]
        return (as_rows, powers, leaving, affine(rows, n), affine(n, n), affine(n, m, True),
                [0.0] * rows, [0.0] * n, W_parts, self._horner_tables(n_top))

    def _sliding_tables(self, N, n_top):
        """The (7) sum at tau = D_c as a running float sum, or None.

        At n_tau = N (D_c <= tau_d) the window of S_k is k - N .. k - 1 and moves on with
        k: S_k = E_s S_{k-1} + C_s(0) u_{k-1} - C_s(N) u_{k-1-N}
        (:func:`controllers._tables.horner_window` without a gain), summed afresh every
        :func:`refresh_steps` steps of the modes' powers and whenever it did not move on
        by one (a switch, the first call). Only for the float step, and only for the exact
        discretisation with ``shift >= 0`` (every input in the window is final when step k
        runs). Returns (f, the table of each mode, the refresh interval).
        """
        if (self._floats is None or self._e != 1 or self._shift < 0 or n_top != N
                or not self._with_seven):
            return None
        refresh = refresh_steps([pw.table for pw in self._seven_powers])
        if refresh < MIN_REFRESH:
            return None
        tables = []
        for C, S in zip(self._seven_cols, self._seven_sums):
            n, m = C.shape[0], S.m
            blocks = C.reshape(n, C.shape[1] // m, m)       # block b: C_s(Q - 1 - b)
            tables.append(tuple(np.concatenate([S.E.ravel(), blocks[:, -1].ravel(),
                                                -blocks[:, -1 - N].ravel()]).tolist()))
        return horner_window(n, m, gain=False), tables, refresh

    def _horner_tables(self, n_top):
        """The window product of the float step as a running sum, or None.

        With one averaged triple (K, E, G) (:meth:`_average_tables`: U1 and the
        single-mode predictor) the stacked window columns are ``W(r) = [K; I] E^r G``
        (r = jb - j), so ``W window = [K; I] H`` with the Horner sum ``H = sum_{j=ja}^{jb}
        E^{jb - j} G u_j`` of :class:`controllers._tables.SlidingSum`. From step to step
        H moves on by ``E H + G u_{k-1}``, minus ``E^(N - n_tau) G u_ja`` for the term that
        leaves, in the same call as the prediction P = E^(N - n_tau) X_t + H and u_k = K P
        (:func:`controllers._tables.horner_window`); it is summed afresh from the
        history every :func:`refresh_steps` steps and whenever the window did not move on
        by one (a switch, the first call). At n = 2, m = 1, D/h = 1000 that replaces a
        1,000-term product and its NumPy calls by some twenty float operations.

        Not for U2: its p sums cost more float operations than the one product (at n = 2,
        m = 1, 48,100 against 46,900 instructions per call). Only for the exact
        discretisation with ``shift >= 0``, where the window ends at u_{k-1} and every
        input in it is final when step k runs; and only if [K; I] E^r G reproduces the
        stacked columns and K E^(N - n_tau) the rows M(n_tau) (they do by construction;
        the check keeps a change elsewhere from going unnoticed). Returns (f, its table
        for each n_tau of the step before, the refresh interval, the sliding sum that
        gives H in full, m zeros, E^(N - n_tau) row-major for each n_tau).
        """
        if self._e != 1 or self._shift < 0 or len(self._tail_sums) != 1:
            return None
        H, W = self._stacked
        _, rows, n = H.shape
        m, (S,), (K,) = rows - n, self._tail_sums, self._avg_gains
        N = S.flat.shape[1] // m - 1
        refresh = refresh_steps([self._avg_powers[0].table])
        rebuilt = np.vstack([K, np.eye(n)]) @ S.flat[:, m:]
        gains = K @ H[:, m:]
        if (refresh < MIN_REFRESH
                or not np.allclose(rebuilt, W[:, m:], rtol=0, atol=1e-12 * np.max(np.abs(W)))
                or not np.allclose(gains, H[:, :m], rtol=0,
                                   atol=1e-12 * np.max(np.abs(H[:, :m])))):
            return None
        # for each n_tau of the step before: E, G, -E^(N - n_tau) G (block n_tau of the
        # columns: the term leaving then) and K, row-major
        count = n_top + 1
        leaving = S.flat[:, :count * m].reshape(n, count, m).transpose(1, 0, 2)
        fixed = np.concatenate([S.E.ravel(), S.flat[:, N * m:].ravel()])
        tables = list(map(tuple, np.hstack([np.tile(fixed, (count, 1)),
                                            -leaving.reshape(count, n * m),
                                            np.tile(K.ravel(), (count, 1))]).tolist()))
        E_rows = [tuple(r) for r in H[:, m:].reshape(count, -1).tolist()]
        return horner_window(n, m), tables, refresh, S, [0.0] * m, E_rows

    def _step_floats(self, k, x, nt, s):
        """:meth:`step` of the stacked tables on Python floats (see :meth:`_float_tables`);
        returns u_k as a list (the history's ``begin_step`` has run where it is lazy)."""
        (H_rows, powers, leaving, stacked, power, remove, no_window, zeros, W_parts,
         horner) = self._floats
        hist, N, e, m = self._hist, self._N, self._e, self.n_inputs
        Xt = x if type(x) is list else x.tolist()
        if self._with_seven:
            if nt >= e:             # else the (7) sum is empty
                S = self._dwell_sum_floats(k, nt, s, leaving[s], remove)
                if nt or S is not None:
                    Xt = power(powers[s][nt], Xt, zeros if S is None else S)
            else:
                self._S_key = None
        if nt > N - e:
            y = stacked(H_rows[nt], Xt, no_window)
        elif horner is None:
            y = stacked(H_rows[nt], Xt,
                        hist.window(k - N + nt, k - e).dot(W_parts[nt]).tolist())
        else:
            # the window k - N + n_tau .. k - 1 by its running sum (:meth:`_horner_tables`)
            f, tables, refresh, full, none, E_rows = horner
            ja, st = k - N + nt, self._window_state
            if (st is not None and st[0] == k - 1 and st[4] < refresh
                    and 0 <= ja - st[1] <= 1):
                _, ja0, nt0, Hs, age = st
                Hs, y = f(tables[nt0], Hs, hist.value_floats(k - 1),
                          hist.value_floats(ja0) if ja > ja0 else none, E_rows[nt], Xt)
                self._window_state = (k, ja, nt, Hs, age + 1)
            else:               # in full, and the product directly
                Hs = full.value(k, ja, k - 1, k - 1, hist).tolist()
                self._window_state = (k, ja, nt, Hs, 0)
                y = stacked(H_rows[nt], Xt, hist.window(ja, k - 1).dot(W_parts[nt]).tolist())
        u = y[:m]
        self._stacked_P = y[m:]
        hist.end_step(k, u)
        return u

    def _dwell_sum_floats(self, k, nt, s, leaving, remove):
        """:meth:`_dwell_sum` on Python floats (None for an empty sum)."""
        N, e, m, hist = self._N, self._e, self.n_inputs, self._hist
        ja, jb = k - N, k - N + nt - e
        if jb < ja:
            self._S_key = None
            return None
        key = (k + nt, s)
        sliding = self._sliding
        if key == self._S_key and self._S_final and self._S_k == k - 1:
            self._S = remove(leaving[nt], hist.value_floats(k - 1 - N), self._S)
        elif (sliding is not None and nt == N and self._S_key == (k - 1 + N, s)
              and self._S_k == k - 1 and self._S_age < sliding[2]):
            # tau = D_c: the window k - N .. k - 1 moved on by one (:meth:`_sliding_tables`)
            self._S, _ = sliding[0](sliding[1][s], self._S, hist.value_floats(k - 1),
                                    hist.value_floats(k - 1 - N))
            self._S_key = key
            self._S_age += 1
        else:
            C = self._seven_cols[s]
            Q = C.shape[1] // m
            self._S = C[:, (Q - 1 - nt + e) * m:Q * m].dot(hist.window(ja, jb)).tolist()
            self._S_key = key
            self._S_final = jb <= k - 1 + min(self._shift, 0)
            self._S_age = 0
        self._S_k = k
        return self._S
