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

from controllers._tables import affine

#: Largest n (m + n) whose step runs on Python floats (measured: at n = 2, m = 1 a NumPy
#: product of these sizes costs about as much as the whole float step).
FLOAT_SIZE = 12
#: Largest number of table entries kept as Python floats for that (~32 bytes each).
FLOAT_ENTRIES = 400_000


class SmallStep:
    """The shortcuts of :class:`controllers.predictors._LinearPredictor` (reads its tables)."""

    def _stacked_tables(self, N, n_top):
        """[M(n_tau); averaged E^(N - n_tau)] and [c; averaged input columns], or None.

        For small problems (the averaged power table and input columns of
        :meth:`predict` exist, and tau < D_c) u_k and the prediction share their two
        products: ``y = H[n_tau] X_t + W[:, (n_tau + e) m:] window``, u_k = y[:m] and
        P = y[m:]; the c columns are shifted by e blocks so that both parts read the same
        window. The prediction then costs n more rows in the same two calls.
        """
        if self._pred_direct is None or self._full is not None:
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
        entries = (n_top + 1) * (rows * n + p * (n * n + n * m))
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
                [0.0] * rows, [0.0] * n, W_parts)

    def _step_floats(self, k, x, nt, s):
        """:meth:`step` of the stacked tables on Python floats (see :meth:`_float_tables`);
        returns u_k as a list (``begin_step`` has run)."""
        H_rows, powers, leaving, stacked, power, remove, no_window, zeros, W_parts = self._floats
        hist, N, e, m = self._hist, self._N, self._e, self.n_inputs
        Xt = x.tolist()
        if self._with_seven:
            S = self._dwell_sum_floats(k, nt, s, leaving[s], remove)
            if nt or S is not None:
                Xt = power(powers[s][nt], Xt, zeros if S is None else S)
        if nt <= N - e:
            w = hist.window(k - N + nt, k - e).dot(W_parts[nt]).tolist()
        else:
            w = no_window
        y = stacked(H_rows[nt], Xt, w)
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
        if key == self._S_key and self._S_final and self._S_k == k - 1:
            self._S = remove(leaving[nt], hist.value_floats(k - 1 - N), self._S)
        else:
            C = self._seven_cols[s]
            Q = C.shape[1] // m
            self._S = C[:, (Q - 1 - nt + e) * m:Q * m].dot(hist.window(ja, jb)).tolist()
            self._S_key = key
            self._S_final = jb <= k - 1 + min(self._shift, 0)
        self._S_k = k
        return self._S
