"""Predictor feedbacks U1 (3)-(7) and U2 (10)-(12), and the baselines.

The exact predictor (18), which looks ahead in the switching signal, is
:class:`controllers.exact.ExactPredictor`.

Every law here is linear in the measured state and in the stored inputs, with
coefficients that depend only on (n_tau, mode) (U1, U2, single mode). All coefficient
sequences are built once at construction (one augmented-matrix exponential per mode,
powers by doubling); a step is a few matrix-vector products on contiguous slices of a
ring buffer. The formulas, both discretisations and both history alignments are those of
``docs/architecture.md``.

Notation: D_c = N h (``delay``), tau_d = n_d h, tau(t_k) = n_tau h, s = sigma(tau_0) the
mode at the last switch seen, E_i = e^{A_i h}, Gamma_i = int_0^h e^{A_i r} dr B_i,
e = 1 for ``discretization="exact"`` and 0 for ``"compat"``.

``"compat"`` is the published scripts' scheme, ``docs/architecture.md`` "Compat
discretisation", including what the two ``*_no_dwell_time.m`` scripts do without dwell
knowledge: U1 keeps the one-term left-rule sum of (7) with the mode of t0 for ever
(``U1_no_dwell_time.m``) and U2 uses X(t + tau) = X(t) (``U2_no_dwell_time.m``). These
two rules decide the published Table 1 rows 834 and 781. Without dwell knowledge the (7)
part never tracks switches; in the exact discretisation it is empty whenever tau = 0.
"""

from __future__ import annotations

import numpy as np

from controllers import _checks
from controllers._small_step import SmallStep
from controllers._tables import (
    InputHistory,
    MatrixPowers,
    SlidingSum,
    column_powers,
    flat_reversed,
    row_powers,
)
from controllers.base import Controller
from controllers.protocol import ControllerInputs
from swdelay.constants import DISCRETIZATIONS, HISTORIES
from swdelay.errors import ConfigurationError
from swdelay.linalg import zoh
from swdelay.validation import Problems

__all__ = ["AveragePredictor", "AveragingPredictor", "StateFeedback", "SingleModePredictor"]

class _LinearPredictor(SmallStep, Controller):
    """Common engine of U1, U2 and the single-mode predictor.

    u_k = M(n_tau) X_t + sum_{j=k-N+n_tau}^{k-e} c(k - j) u_j, with
    X_t = E_s^{n_tau} x_k + S_k the prediction (7) of x(t_k + tau) in the current mode s,
    M(n_tau) = (1/q) sum_i K_i E_i^{N - n_tau} and c(l) = (1/q) sum_i K_i F_i(l) over the
    q averaged triples (K_i, A_i, B_i) (q = 1 for U1), F_i(l) = E_i^{l-1} Gamma_i (exact)
    or h E_i^l B_i (compat). The (7) part S_k = sum_{j=k-N}^{k-N+n_tau-e} C_s(k + n_tau -
    N - e - j) u_j, C_s(r) = E_s^r Gamma_s (exact) or h E_s^r B_s (compat), is kept up to
    date in O(n m) per step inside a dwell window (where k + n_tau is constant) and
    recomputed in full when the window changes.
    """

    def _build(self, *, A, B, averaged, h, N, n_d, use_dwell_time, discretization, shift,
               with_dwell_part=True):
        self._e = 1 if discretization == "exact" else 0
        n_top = min(n_d, N) if (use_dwell_time and n_d is not None) else 0
        self._with_seven = with_dwell_part
        cols_by_mode = self._average_tables(averaged, h, N, n_top)
        self._seven_cols, self._seven_powers, self._seven_sums = [], [], []
        self._full = None
        if with_dwell_part:
            self._dwell_tables(A, B, h, N, n_top, cols_by_mode)
        self._hist = InputHistory(B.shape[2], N, shift, reads_k=self._e == 0)
        self._shift = shift
        self._q = len(averaged)
        self._stacked = self._stacked_tables(N, n_top)
        self._floats = self._float_tables(n_top)
        self._sliding = self._sliding_tables(N, n_top)
        if self._floats is not None:
            self._hist.use_floats()

    def _average_tables(self, averaged, h, N, n_top):
        """M(n_tau) and c(l) of (4)/(12), averaged over triples, and each triple's columns.

        Returns the input columns of each averaged plant mode (reused for (7) by U2).
        """
        q = len(averaged)
        m, n = averaged[0][0].shape
        M = np.zeros((n_top + 1, m, n))
        c = np.zeros((N + 1, m, m))
        self._avg_powers, self._tail_sums, self._avg_gains = [], [], []
        cols_by_mode = {}
        for K_i, A_i, B_i, mode in averaged:
            E_i, Gam_i = zoh(A_i, B_i, h)
            G_i = Gam_i if self._e else h * B_i
            R = row_powers(K_i, E_i, N + 1)
            M += R[N - n_top:][::-1] / q
            if self._e:
                c[1:] += (R[:N] @ G_i) / q
            else:
                c += (R @ G_i) / q
            del R
            flat = flat_reversed(column_powers(G_i, E_i, N + 1))
            if mode is not None:
                cols_by_mode[mode] = flat
            self._tail_sums.append(SlidingSum(E_i, flat, m))
            self._avg_gains.append(np.asarray(K_i, dtype=float))
            self._avg_powers.append(MatrixPowers(E_i, N))
        self._M = np.ascontiguousarray(M)
        self._c = flat_reversed(c)
        self._pred_direct = None
        small = (N + 1) * n * m <= SlidingSum.direct_size
        if small and all(pw.table is not None for pw in self._avg_powers):
            # small problems: the recorded prediction is two products on averaged tables
            self._pred_direct = (sum(pw.table for pw in self._avg_powers) / q,
                                 sum(S.flat for S in self._tail_sums) / q)
        return cols_by_mode

    def _dwell_tables(self, A, B, h, N, n_top, cols_by_mode):
        """The columns C_s(r), r <= n_top, and powers E_s^q of (7) for every plant mode."""
        p, n, _ = B.shape
        for s in range(p):
            E_s, Gam_s = zoh(A[s], B[s], h)
            C_s = cols_by_mode.get(s)
            if C_s is None:
                G_s = Gam_s if self._e else h * B[s]
                C_s = flat_reversed(column_powers(G_s, E_s, n_top + 1))
            self._seven_cols.append(C_s)
            self._seven_powers.append(MatrixPowers(E_s, n_top))
            self._seven_sums.append(SlidingSum(E_s, C_s, B.shape[2]))
        if n_top == N:
            # tau = D_c (D_c <= tau_d): k + n_tau moves with k, so S_k cannot be updated
            # in place; project (7) through M(N) once and step in input space instead
            # (large problems; small ones take the stacked tables, and their float step
            # keeps S_k as a running sum, SmallStep._sliding_tables)
            self._full = [(self._M[N] @ self._seven_powers[s].apply(N, np.eye(n)),
                           self._M[N] @ self._seven_cols[s]) for s in range(p)]

    @property
    def nbytes(self) -> int:
        """Bytes held by the precomputed tables and the ring buffer."""
        total = self._M.nbytes + self._c.nbytes + self._hist.nbytes
        if self._stacked is not None:
            total += self._stacked[0].nbytes + self._stacked[1].nbytes
        total += sum(pw.nbytes for pw in self._avg_powers + self._seven_powers)
        total += sum(G.nbytes + Dc.nbytes for G, Dc in self._full or [])
        flats = {id(S.flat): S.flat.nbytes for S in self._tail_sums + self._seven_sums}
        if self._pred_direct is not None:
            total += self._pred_direct[0].nbytes + self._pred_direct[1].nbytes
        return total + sum(flats.values())

    def reset_state(self) -> None:
        """Refill the input history with u_history and clear the running sums."""
        self._hist.reset(self._u_hist)
        self._S = np.zeros(self.n_states)
        self._S_key = None
        self._S_age = 0
        self._last = None
        self._window_state = None
        for S in self._tail_sums + self._seven_sums:
            S.clear()

    def step(self, k, x, sigma):
        """u_k of (4) or (12); the prediction is left to :meth:`predict` (small problems:
        computed with u_k, see :meth:`_stacked_tables`)."""
        hist = self._hist
        if hist.lazy:
            hist.begin_step(k)
        if self._floats is not None:
            return self._step_floats(k, x, self._n_tau, self._s0 - 1)
        N, e, m = self._N, self._e, self.n_inputs
        nt = self._n_tau
        s = self._s0 - 1
        if self._stacked is not None:
            H, W = self._stacked
            Xt = x
            if self._with_seven:
                S = self._dwell_sum(k, nt, s)
                if nt or type(S) is np.ndarray:     # else E^0 x + 0.0, x itself
                    Xt = self._seven_powers[s].table[nt].dot(x) + S
            y = H[nt].dot(Xt)
            if nt <= N - e:
                y += W[:, (nt + e) * m:].dot(hist.window(k - N + nt, k - e))
            u = y[:m]
            self._stacked_P = y[m:]
            hist.end_step(k, u)
            return u
        if nt == N and self._full is not None and self._with_seven:
            G, Dc = self._full[s]
            Q = Dc.shape[1] // m
            u = np.dot(G, x) + np.dot(Dc[:, (Q - 1 - N + e) * m:], hist.window(k - N, k - e))
            Xt = None
            self._S_key = None
        elif self._with_seven:
            Xt = self._seven_powers[s].apply(nt, x) + self._dwell_sum(k, nt, s)
            u = np.dot(self._M[nt], Xt)
        else:
            Xt = x
            u = np.dot(self._M[nt], Xt)
        ja, jb = k - N + nt, k - e
        if jb >= ja:
            u += np.dot(self._c[:, nt * m:(N - e + 1) * m], hist.window(ja, jb))
        self._last = (k, nt, Xt, x, s)
        hist.end_step(k, u)
        return u

    def _dwell_sum(self, k, nt, s):
        """S_k of (7): the input part of X(t_k + tau), maintained incrementally."""
        N, e, m, hist = self._N, self._e, self.n_inputs, self._hist
        ja, jb = k - N, k - N + nt - e
        if jb < ja:
            self._S_key = None
            return 0.0
        key = (k + nt, s)
        C = self._seven_cols[s]
        Q = C.shape[1] // m
        if key == self._S_key and self._S_final and self._S_k == k - 1:
            r = Q - 1 - (nt + 1 - e)
            self._S = self._S - C[:, r * m:(r + 1) * m].dot(hist.value(k - 1 - N))
        else:
            self._S = np.dot(C[:, (Q - 1 - nt + e) * m:Q * m], hist.window(ja, jb))
            self._S_key = key
            self._S_final = jb <= k - 1 + min(self._shift, 0)
        self._S_k = k
        return self._S

    @property
    def loop_takes_floats(self) -> bool:
        """True on the small path of Python floats, when the class keeps :meth:`step`,
        :meth:`predict`, :meth:`loop_prediction` and ``loop_call`` (then nothing reads x
        as an array)."""
        return self._floats is not None and self._keeps_float_step(_LinearPredictor)

    def loop_prediction(self):
        """The prediction as computed: a list of floats on the small path (unless a
        subclass overrides :meth:`predict`)."""
        if self._floats is not None and type(self).predict is _LinearPredictor.predict:
            return self._stacked_P
        return self.prediction

    def predict(self) -> np.ndarray:
        """The prediction of x(t_k + D_c) of the last call: P of (4), or (1/p) sum_i P_i.

        Computed on first read after a call, because u_k itself needs only its projection
        through the gains. Read after every call (as a co-simulation recording it does),
        it is kept up to date in Horner form at O(q (n^2 log N + n m)) per read (q
        averaged triples: 1 for U1, p for U2), with a full O(q N n m) recomputation every
        512 steps; read only now and then, each read costs O(q N n m).
        """
        if self._floats is not None:
            return np.array(self._stacked_P)
        if self._stacked is not None:
            return self._stacked_P
        k, nt, Xt, x, s = self._last
        N, e, hist = self._N, self._e, self._hist
        jf = k - 1 + min(self._shift, 0)
        if Xt is None:
            Xt = self._seven_powers[s].apply(N, x) + self._seven_sums[s].value(
                k, k - N, k - e, jf, hist)
        if self._pred_direct is not None:
            powers, flat = self._pred_direct
            m = self.n_inputs
            P = np.dot(powers[N - nt], Xt)
            if nt <= N - e:
                P += np.dot(flat[:, (nt + e) * m:], hist.window(k - N + nt, k - e))
            return P
        P = sum(pw.apply(N - nt, Xt) for pw in self._avg_powers)
        for S in self._tail_sums:
            P = P + S.value(k, k - N + nt, k - e, jf, hist)
        return P / self._q


def _dwell_keywords(inputs: ControllerInputs) -> dict:
    return {"delay": inputs.delay, "h": inputs.h, "tau_d": inputs.tau_d,
            "use_dwell_time": inputs.use_dwell_time, "discretization": inputs.discretization}


def _history_keywords(inputs: ControllerInputs) -> dict:
    return {"history": inputs.history, "true_delay": inputs.true_delay}


class AveragePredictor(_LinearPredictor):
    """U1, the average predictor feedback of eqs (3)-(7).

    u(t) = K_bar ( e^{A_bar (D_c - tau)} X(t + tau) + int_{t+tau-D_c}^t e^{A_bar (t-theta)}
    B_bar U(theta) dtheta ), with X(t + tau) the exact prediction (7) in the current mode
    over [t, t + tau] and tau from the dwell-time logic (5)-(6).

    Parameters
    ----------
    A, B : array_like, shapes (p, n, n) and (p, n, m)
        The plant's modes (1).
    A_bar, B_bar, K_bar : array_like, shapes (n, n), (n, m), (m, n)
        Average matrices (8) and gain (9); A_bar + B_bar K_bar must be Hurwitz.
    delay : float
        D_c, the delay the controller assumes; a positive multiple of h.
    h : float
        The sample time.
    tau_d : float
        The minimum dwell time (2), a positive multiple of h; may be None when
        ``use_dwell_time=False``.
    use_dwell_time : bool
        False gives tau = 0 always (the design without dwell-time knowledge).
    discretization : {"exact", "compat"}
        "exact": sums exact for inputs held over each step; "compat": the published left
        Riemann sums (``docs/architecture.md``).
    history : {"own", "published"}
        "own": the controller's own outputs; "published": the alignment of the published
        robustness scripts, which needs ``true_delay``.
    true_delay : float, optional
        The plant's delay D (a multiple of h), for ``history="published"``.

    Notes
    -----
    Step cost (u_k alone): O(N m^2) for the input sum (one dot product on a contiguous
    slice), O(n m) for the running (7) sum inside a dwell window (where t + tau is constant),
    O(n_tau n m) once after each switch, and O(n^2) (power table) or O(n^2 log2 n_top)
    (repeated squaring) for E_s^{n_tau} x_k. In the tau = D_c regime (D_c <= tau_d) the
    step is O(N m^2 + n m). Reading :attr:`prediction` after every call adds
    O(n^2 log2 N + n m) (Horner form, see :class:`controllers._tables.SlidingSum`).

    Memory (bytes): 8 [(n_top + 1) m n + (N + 1)(m^2 + n m) + p (n_top + 1) n m + 2 L m]
    plus the power tables (``8 (q + 1) n^2`` each when that is below
    ``controllers._tables.TABLE_BYTES`` = 4 MiB, else ``8 n^2 log2 q``) and, when
    n_top = N, 8 p (N + 1) m^2 + 8 p m n; here n_top = min(n_d, N) (0 without dwell time)
    and L = N + max(N_true - N, 0) + 2. Construction holds 16 (N + 1) m n more, briefly.
    For n = 50, m = 1, N = 1e5, p = 2, n_d = 5e4 this is about 100 MB (peak 120 MB).
    """

    name = "U1"
    uses_dwell_time = True
    needs_averages = True
    histories = HISTORIES
    discretizations = DISCRETIZATIONS

    def __init__(self, A, B, A_bar, B_bar, K_bar, *, delay, h, tau_d, use_dwell_time=True,
                 discretization="exact", history="own", true_delay=None):
        A, B = _checks.modes(A, B)
        p, n, m = B.shape
        problems = Problems()
        A_bar = problems.array(A_bar, "A_bar", 2, (n, n))
        B_bar = problems.array(B_bar, "B_bar", 2, (n, m))
        K_bar = problems.array(K_bar, "K_bar", 2, (m, n))
        h, N, n_d, shift = _checks.common_options(problems, h, delay, tau_d, use_dwell_time,
                                            discretization, history, true_delay)
        _checks.mode_gains(problems, A, B, None)
        if A_bar is not None and B_bar is not None and K_bar is not None:
            _checks.hurwitz(problems, A_bar + B_bar @ K_bar, "A_bar + B_bar K_bar")
        problems.raise_if_any()
        params = {"A": A, "B": B, "A_bar": A_bar, "B_bar": B_bar, "K_bar": K_bar,
                  "tau_d": None if n_d is None else n_d * h,
                  "use_dwell_time": bool(use_dwell_time),
                  "discretization": discretization, "history": history,
                  "true_delay": None if true_delay is None else float(true_delay)}
        self._build(A=A, B=B, averaged=[(K_bar, A_bar, B_bar, None)], h=h, N=N, n_d=n_d,
                    use_dwell_time=use_dwell_time, discretization=discretization,
                    shift=shift)
        super().__init__(n_states=n, n_inputs=m, n_modes=p, h=h, delay_steps=N,
                         dwell_steps=n_d, use_dwell_time=use_dwell_time, parameters=params)

    @classmethod
    def from_inputs(cls, inputs: ControllerInputs) -> AveragePredictor:
        """U1 with ``inputs.averages`` = (A_bar, B_bar, K_bar)."""
        if inputs.averages is None:
            raise ConfigurationError("U1: needs the average matrices (A_bar, B_bar, K_bar)")
        return cls(inputs.A, inputs.B, *inputs.averages, **_dwell_keywords(inputs),
                   **_history_keywords(inputs))


class AveragingPredictor(_LinearPredictor):
    """U2, the averaging of predictor feedbacks of eqs (10)-(12).

    u(t) = (1/p) sum_i K_i P_i(t), P_i(t) = e^{A_i (D_c - tau)} X(t + tau)
    + int_{t+tau-D_c}^t e^{A_i (t-theta)} B_i U(theta) dtheta, with X(t + tau) from (7).
    The recorded :attr:`prediction` is (1/p) sum_i P_i.

    The mode average is folded at construction into one gain row per n_tau,
    (1/p) sum_i K_i E_i^{N - n_tau}, and one input-coefficient sequence
    (1/p) sum_i K_i E_i^{l-1} Gamma_i, so a step costs the same for any p.

    Parameters
    ----------
    A, B : array_like, shapes (p, n, n) and (p, n, m)
        The plant's modes (1).
    K : array_like, shape (p, m, n)
        Gains with A_i + B_i K_i Hurwitz.
    delay, h, tau_d, use_dwell_time, discretization, history, true_delay
        As in :class:`AveragePredictor`.

    Notes
    -----
    Step cost: as :class:`AveragePredictor`, independent of p. Memory (bytes):
    8 [(n_top + 1) m n + (N + 1) m^2 + p (N + 1) n m + 2 L m] plus p power tables: each
    mode keeps its full input columns E_i^q G_i, q <= N, which serve both the (7) part
    and the recorded prediction (1/p) sum_i P_i. Reading :attr:`prediction` after every
    call costs O(p (n^2 log2 N + n m)).
    """

    name = "U2"
    uses_dwell_time = True
    histories = HISTORIES
    discretizations = DISCRETIZATIONS

    def __init__(self, A, B, K, *, delay, h, tau_d, use_dwell_time=True,
                 discretization="exact", history="own", true_delay=None):
        A, B = _checks.modes(A, B)
        p, n, m = B.shape
        problems = Problems()
        K = _checks.gains(problems, K, p, m, n)
        h, N, n_d, shift = _checks.common_options(problems, h, delay, tau_d, use_dwell_time,
                                            discretization, history, true_delay)
        _checks.mode_gains(problems, A, B, K)
        problems.raise_if_any()
        params = {"A": A, "B": B, "K": K,
                  "tau_d": None if n_d is None else n_d * h,
                  "use_dwell_time": bool(use_dwell_time),
                  "discretization": discretization, "history": history,
                  "true_delay": None if true_delay is None else float(true_delay)}
        averaged = [(K[i], A[i], B[i], i) for i in range(p)]
        script_no_dwell = discretization == "compat" and not use_dwell_time
        self._build(A=A, B=B, averaged=averaged, h=h, N=N, n_d=n_d,
                    use_dwell_time=use_dwell_time, discretization=discretization,
                    shift=shift, with_dwell_part=not script_no_dwell)
        super().__init__(n_states=n, n_inputs=m, n_modes=p, h=h, delay_steps=N,
                         dwell_steps=n_d, use_dwell_time=use_dwell_time, parameters=params)

    @classmethod
    def from_inputs(cls, inputs: ControllerInputs) -> AveragingPredictor:
        """U2 with the mode gains ``inputs.K``."""
        return cls(inputs.A, inputs.B, inputs.K, **_dwell_keywords(inputs),
                   **_history_keywords(inputs))


class SingleModePredictor(_LinearPredictor):
    """The exact predictor of one fixed mode j for all time, with gain K_j (a baseline).

    u_k = K_j P_k with P_k = e^{A_j D_c} x_k + int_{t-D_c}^t e^{A_j (t-theta)} B_j
    U(theta) dtheta, i.e. the classical predictor feedback for mode j, whatever the
    actual mode. The paper notes such a law may fail to stabilize the switched plant.

    Parameters
    ----------
    A, B : array_like, shapes (p, n, n) and (p, n, m)
        The plant's modes (1).
    K : array_like, shape (p, m, n)
        Gains with A_i + B_i K_i Hurwitz (only K_j is used).
    mode : int
        The mode j (1-based).
    delay, h, discretization
        As in :class:`AveragePredictor`; "compat" is the published exact-predictor sum
        over one constant-mode segment.
    """

    name = "single-mode"
    needs_mode = True
    discretizations = DISCRETIZATIONS

    def __init__(self, A, B, K, *, mode, delay, h, discretization="exact"):
        A, B = _checks.modes(A, B)
        p, n, m = B.shape
        problems = Problems()
        K = _checks.gains(problems, K, p, m, n)
        h, N, _, _ = _checks.common_options(problems, h, delay, None, False, discretization,
                                      "own", None)
        j = None
        if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)) \
                or not 1 <= int(mode) <= p:
            problems.add(f"mode: {_checks.shown(mode)} is not a mode number in 1..{p}")
        else:
            j = int(mode) - 1
        _checks.mode_gains(problems, A, B, K)
        problems.raise_if_any()
        self.mode = j + 1
        params = {"A": A, "B": B, "K": K, "mode": self.mode, "discretization": discretization}
        self._build(A=A, B=B, averaged=[(K[j], A[j], B[j], None)], h=h, N=N, n_d=None,
                    use_dwell_time=False, discretization=discretization, shift=0,
                    with_dwell_part=False)
        super().__init__(n_states=n, n_inputs=m, n_modes=p, h=h, delay_steps=N,
                         parameters=params)

    @classmethod
    def from_inputs(cls, inputs: ControllerInputs) -> SingleModePredictor:
        """The predictor of mode ``inputs.mode`` (required)."""
        if inputs.mode is None:
            raise ConfigurationError("controller.mode: required for type 'single-mode'")
        return cls(inputs.A, inputs.B, inputs.K, mode=inputs.mode, delay=inputs.delay,
                   h=inputs.h, discretization=inputs.discretization)


class StateFeedback(Controller):
    """u_k = K_{sigma_k} x_k: mode-dependent state feedback, no delay compensation (baseline).

    Parameters
    ----------
    A, B : array_like, shapes (p, n, n) and (p, n, m)
        The plant's modes (1), used to validate the gains.
    K : array_like, shape (p, m, n)
        Gains with A_i + B_i K_i Hurwitz.
    h : float
        The sample time.

    Notes
    -----
    ``delay`` is 0, :attr:`tau` is 0 and :attr:`prediction` is x_k itself. Step cost
    O(m n), memory O(p m n).
    """

    name = "state-feedback"
    needs_delay = False
    discretizations = DISCRETIZATIONS

    def __init__(self, A, B, K, *, h):
        A, B = _checks.modes(A, B)
        p, n, m = B.shape
        problems = Problems()
        K = _checks.gains(problems, K, p, m, n)
        h = problems.positive(h, "h")
        _checks.mode_gains(problems, A, B, K)
        problems.raise_if_any()
        self._K = K
        super().__init__(n_states=n, n_inputs=m, n_modes=p, h=h,
                         parameters={"A": A, "B": B, "K": K})

    @classmethod
    def from_inputs(cls, inputs: ControllerInputs) -> StateFeedback:
        """u = K_sigma x with the mode gains ``inputs.K``."""
        return cls(inputs.A, inputs.B, inputs.K, h=inputs.h)

    @property
    def nbytes(self) -> int:
        """Bytes held by the gains."""
        return self._K.nbytes

    def step(self, k, x, sigma):
        """u_k = K_{sigma_k} x_k (the prediction is x_k itself)."""
        return np.dot(self._K[sigma - 1], x)
