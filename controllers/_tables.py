"""Precomputed coefficient tables and the input ring buffer shared by the predictors.

Everything here is private to :mod:`controllers.predictors` and :mod:`controllers.exact`.
Powers of a matrix are built by doubling (``X[s:2s] = X[:s] @ E^s`` with ``E^s`` from
repeated squaring), so a table of ``q`` powers costs ``log2(q)`` NumPy calls and each
entry is a product of at most ``log2(q)`` factors, which keeps the rounding error far
below that of a step-by-step recursion.
"""

from __future__ import annotations

import functools
import operator

import numpy as np

#: Largest table of full n x n matrix powers kept in memory (bytes); above it powers are
#: applied to vectors through the binary decomposition of the exponent.
TABLE_BYTES = 4 * 2**20


def row_powers(K: np.ndarray, E: np.ndarray, count: int) -> np.ndarray:
    """Return ``R`` of shape (count, m, n) with ``R[q] = K E^q``."""
    R = np.empty((count,) + K.shape)
    R[0] = K
    size, P = 1, E
    while size < count:
        take = min(size, count - size)
        np.matmul(R[:take], P, out=R[size:size + take])
        size += take
        if size < count:
            P = P @ P
    return R


def column_powers(G: np.ndarray, E: np.ndarray, count: int) -> np.ndarray:
    """Return ``C`` of shape (count, n, m) with ``C[q] = E^q G``."""
    C = np.empty((count,) + G.shape)
    C[0] = G
    size, P = 1, E
    while size < count:
        take = min(size, count - size)
        np.matmul(P, C[:take], out=C[size:size + take])
        size += take
        if size < count:
            P = P @ P
    return C


def flat_reversed(X: np.ndarray) -> np.ndarray:
    """Lay out a stack ``X`` (Q, r, c) as an (r, Q*c) matrix whose column block b is X[Q-1-b].

    A window of inputs stored oldest first then meets its coefficients, which fall with
    the age index, as one contiguous slice: ``flat[:, b0*c:b1*c] @ u_slice.ravel()``.
    """
    Q, r, c = X.shape
    return np.ascontiguousarray(X[::-1].transpose(1, 0, 2).reshape(r, Q * c))


class MatrixPowers:
    """Apply ``E^q`` to a vector for any ``0 <= q <= qmax`` without an exponential.

    A table of all powers is kept when it takes at most :data:`TABLE_BYTES`; otherwise
    the squares ``E^(2^b)`` are kept and ``E^q v`` costs ``popcount(q)`` products.

    Memory: ``8 (qmax + 1) n^2`` bytes with the table, ``8 n^2 log2(qmax)`` without.
    """

    def __init__(self, E: np.ndarray, qmax: int):
        n = E.shape[0]
        self.qmax = int(qmax)
        if 8 * (self.qmax + 1) * n * n <= TABLE_BYTES:
            self.table = column_powers(np.eye(n), E, self.qmax + 1)
            self.squares = None
        else:
            self.table = None
            squares = [E]
            while (1 << len(squares)) <= self.qmax:
                squares.append(squares[-1] @ squares[-1])
            self.squares = squares

    @property
    def nbytes(self) -> int:
        """Bytes held by the table or the squares."""
        if self.table is not None:
            return self.table.nbytes
        return sum(s.nbytes for s in self.squares)

    def apply(self, q: int, v: np.ndarray) -> np.ndarray:
        """Return ``E^q v`` (v of shape (n,) or (n, k))."""
        if self.table is not None:
            return self.table[q].dot(v)
        out = v
        bit = 0
        while q:
            if q & 1:
                out = np.dot(self.squares[bit], out)
            q >>= 1
            bit += 1
        return out.copy() if out is v else out


class InputHistory:
    """Ring buffer of the inputs seen by the predictor formulas, indexed by formula index.

    The formulas of ``docs/architecture.md`` read ``u_j`` for ``k - N <= j <= k``. With
    ``history="own"`` (``shift = 0``) that is the controller's own output ``u_j``; with
    ``history="published"`` (``shift = N_true - N``) it is ``u_{j - shift}``. In both, a
    value not yet computed at step k (output index >= k) is 0, and a formula index j < 0
    reads the constant ``u_history`` (the published scripts skip those terms, which is
    the same thing for their zero history).

    Every value is written twice, at ``i`` and ``i + L`` with ``i = j mod L``, so any
    window of at most L consecutive formula indices is one contiguous slice. Where the
    formulas at step k read formula index k (``reads_k``: the compat scheme, windows to
    u_k) or a history ahead of the plant makes it an output not yet computed
    (``shift < 0``), the output u_k is written lazily at the start of the next step, so
    that a prediction evaluated after the call still sees the window as the formulas saw
    it (:attr:`lazy`: call :meth:`begin_step` at each step). Otherwise no formula of
    step k reads where u_k goes (index k + shift > k - 1), and :meth:`end_step` writes
    it at once.

    Memory: ``16 L m`` bytes with ``L = N + max(shift, 0) + 2``.
    """

    def __init__(self, n_inputs: int, N: int, shift: int = 0, reads_k: bool = True):
        self.N = int(N)
        self.shift = int(shift)
        self.lazy = bool(reads_k) or self.shift < 0
        self.L = self.N + max(self.shift, 0) + 2
        self.buf = np.zeros((2 * self.L, n_inputs))
        self.flat = self.buf.reshape(-1)
        self._pair = self.buf.reshape(2, self.L, n_inputs)   # slots i and i + L
        self.m = n_inputs
        self.pending = None
        self.pending_k = -1
        self._zero = 0.0
        self._cells = memoryview(self.flat)    # scalar stores, a fifth of NumPy's cost

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_cells"]                      # a memoryview does not pickle
        state.pop("begin_step", None)            # nor do bound methods of the instance
        state.pop("end_step", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.flat = self.buf.reshape(-1)
        self._pair = self.buf.reshape(2, self.L, self.m)
        self._cells = memoryview(self.flat)
        if type(self._zero) is list:            # it took floats: the same set-up again
            self.use_floats()

    def use_floats(self) -> None:
        """Take the values to write as lists of Python floats (scalar stores, no arrays)."""
        self._zero = [0.0] * self.m
        if self.m == 1:
            if self.lazy:
                self.begin_step = self._begin_step_scalar
            else:
                self.end_step = self._end_step_scalar

    def _begin_step_scalar(self, k: int) -> None:
        """:meth:`begin_step` for one input given as a list of one float, stores inlined."""
        cells, L = self._cells, self.L
        if self.pending is not None:
            i = (self.pending_k + self.shift) % L
            cells[i] = cells[i + L] = self.pending[0]
            self.pending = None
        if self.shift <= 0:
            i = k % L
            cells[i] = cells[i + L] = 0.0

    def reset(self, u_history: np.ndarray) -> None:
        """Fill every slot with ``u_history`` and forget pending writes."""
        self.buf[:] = u_history
        self.pending = None
        self.pending_k = -1

    def begin_step(self, k: int) -> None:
        """Commit the output of step k - 1 and clear the slot of formula index k if needed."""
        if self.pending is not None:
            self._write(self.pending_k + self.shift, self.pending)
            self.pending = None
        if self.shift <= 0:
            self._write(k, self._zero)

    def _end_step_scalar(self, k: int, u: list) -> None:
        """:meth:`end_step` for one input given as a list of one float, not :attr:`lazy`
        (then k + shift >= 0)."""
        i = (k + self.shift) % self.L
        self._cells[i] = self._cells[i + self.L] = u[0]

    def end_step(self, k: int, u: np.ndarray) -> None:
        """Remember u_k: committed by the next :meth:`begin_step` where :attr:`lazy`,
        else written now."""
        if k + self.shift >= 0:
            if self.lazy:
                self.pending = u
                self.pending_k = k
            else:
                self._write(k + self.shift, u)

    def _write(self, j: int, value) -> None:
        if type(value) is list:         # a few Python floats: scalar stores are cheaper
            i = (j % self.L) * self.m
            far, cells = i + self.L * self.m, self._cells
            if self.m == 1:
                cells[i] = cells[far] = value[0]
                return
            for d, v in enumerate(value):
                cells[i + d] = cells[far + d] = v
        else:
            self._pair[:, j % self.L] = value

    def window(self, ja: int, jb: int) -> np.ndarray:
        """Return formula indices ja..jb (oldest first) as a flat view of length (jb-ja+1) m."""
        i = (ja % self.L) * self.m
        return self.flat[i:i + (jb - ja + 1) * self.m]

    def value(self, j: int) -> np.ndarray:
        """Return the single value at formula index j, shape (m,)."""
        return self.buf[j % self.L]

    def value_floats(self, j: int) -> list[float]:
        """:meth:`value` as a list of Python floats."""
        i = (j % self.L) * self.m
        if self.m == 1:
            return [self._cells[i]]
        return self._cells[i:i + self.m].tolist()

    @property
    def nbytes(self) -> int:
        """Bytes held by the buffer."""
        return self.buf.nbytes


class SlidingSum:
    """Running value of ``sum_{j=ja}^{jb} E^{jb-j} G u_j`` over a window that slides with k.

    ``flat`` holds the columns ``E^q G`` laid out by :func:`flat_reversed` (block b is
    ``E^{Q-1-b} G``). The part over final inputs (formula index <= jf, values that will
    not change any more) is kept in Horner form ``H = sum_{j<=jf} E^{jf-j} G u_j`` and
    moved on by ``H <- E H + G u_jf - (terms leaving at the old end)`` when jf advances,
    or by the removals alone when it stays (a window with a fixed end): O(n^2 + n m) per
    step. The few non-final terms (jf < j <= jb) are added fresh each time. Because the
    Horner recursion multiplies its own rounding errors by E, the sum is recomputed in
    full every ``refresh`` steps (amortised O(N n m / refresh)) and whenever the call is
    not the direct successor of the previous one. Short windows (``direct_size``) are
    always summed directly.
    """

    refresh = 512
    #: Below this many coefficients (terms * n * m) one direct product is cheaper than the
    #: bookkeeping of the running form.
    direct_size = 16384

    def __init__(self, E: np.ndarray, flat: np.ndarray, m: int):
        self.E, self.flat, self.m = E, flat, m
        self.Q = flat.shape[1] // m
        self._nm = flat.shape[0] * m
        # a small table is also kept transposed: window @ flat.T is one BLAS call cheaper
        # than flat @ window over few rows (1.0 vs 1.8 us for 2 x 1000 here)
        self.flat_t = (np.ascontiguousarray(flat.T) if flat.size <= self.direct_size
                       else None)
        self._powers: dict[int, np.ndarray] = {}
        #: the longest window summed directly, and its column blocks by window length
        self._direct_terms = self.direct_size // self._nm
        self._direct: dict[int, np.ndarray] = {}
        self.clear()

    def clear(self) -> None:
        """Forget the running state (the next call recomputes in full)."""
        self.state = None

    def _cols(self, q_hi: int, q_lo: int) -> np.ndarray:
        """Columns E^q G for q = q_hi down to q_lo, as a contiguous block slice."""
        return self.flat[:, (self.Q - 1 - q_hi) * self.m:(self.Q - q_lo) * self.m]

    def value(self, k: int, ja: int, jb: int, jf: int, hist: InputHistory) -> np.ndarray:
        """The sum at step k over formula indices ja..jb, with inputs final up to jf."""
        terms = jb - ja + 1
        if terms <= self._direct_terms:
            self.state = None
            if terms <= 0:
                return np.zeros(self.E.shape[0])
            cols = self._direct.get(terms)
            if cols is None:
                cols = self._direct_cols(terms)
            if self.flat_t is not None:
                return hist.window(ja, jb).dot(cols)
            return cols.dot(hist.window(ja, jb))
        jf = min(jf, jb)
        H = self._final_part(k, ja, jf, hist)
        out = H if jb == jf or H is None else np.dot(self._power(jb - jf), H)
        if jb > jf:
            tail = np.dot(self._cols(jb - max(jf + 1, ja), 0), hist.window(max(jf + 1, ja), jb))
            out = tail if out is None else out + tail
        return np.zeros(self.E.shape[0]) if out is None else out

    def _direct_cols(self, terms: int) -> np.ndarray:
        """The columns E^q G, q = terms - 1 .. 0, of a direct sum (kept per length):
        rows of :attr:`flat_t` when it exists, else columns of :attr:`flat`."""
        a, b = (self.Q - terms) * self.m, self.Q * self.m
        cols = self.flat_t[a:b] if self.flat_t is not None else self.flat[:, a:b]
        self._direct[terms] = cols
        return cols

    def _power(self, q: int) -> np.ndarray:
        """E^q for the small, fixed offset q = jb - jf (cached)."""
        P = self._powers.get(q)
        if P is None:
            P = np.linalg.matrix_power(self.E, q)
            self._powers[q] = P
        return P

    def _final_part(self, k, ja, jf, hist):
        if ja > jf:
            self.state = None
            return None
        st = self.state
        if (st is not None and st[0] == k - 1 and jf - 1 <= st[2] <= jf and st[1] <= ja
                and st[4] < self.refresh):
            _, ja0, jf0, H, age = st
            if jf0 < jf:
                H = np.dot(self.E, H) + np.dot(self._cols(0, 0), hist.value(jf))
            if ja > ja0:
                H = H - np.dot(self._cols(jf - ja0, jf - ja + 1), hist.window(ja0, ja - 1))
            age += 1
        else:
            H = np.dot(self._cols(jf - ja, 0), hist.window(ja, jf))
            age = 0
        self.state = (k, ja, jf, H, age)
        return H


def _generated(text: str, name: str):
    """The function ``f`` that ``text`` defines, named ``name`` in this module: a name
    :func:`__getattr__` resolves again, so that pickle finds it by reference."""
    namespace: dict = {}
    exec(text, namespace)  # noqa: S102
    f = namespace["f"]
    f.__name__ = f.__qualname__ = name
    f.__module__ = __name__
    return f


def affine(rows: int, cols: int, subtract: bool = False):
    """``f(A, x, b)`` = A x + b (or b - A x) on Python floats, unrolled for these sizes.

    ``A`` is a flat row-major sequence of rows * cols floats, ``x`` and ``b`` sequences;
    the result is a list. Below a dozen or so entries NumPy's cost per call (about a
    microsecond) exceeds the arithmetic many times, and a generic Python loop is slower
    still, so the few products of a small step are written out once per size. Each row
    is summed left to right, as ``(A[i, 0] x[0] + A[i, 1] x[1] + ...) + b[i]``.
    """
    return _affine(operator.index(rows), operator.index(cols), bool(subtract))


@functools.cache
def _affine(rows: int, cols: int, subtract: bool):
    rows_text = []
    for i in range(rows):
        dot = " + ".join(f"A[{i * cols + j}] * x[{j}]" for j in range(cols)) or "0.0"
        rows_text.append(f"b[{i}] - ({dot})" if subtract else f"{dot} + b[{i}]")
    return _generated(f"def f(A, x, b):\n    return [{', '.join(rows_text)}]",
                      f"_affine_{rows}_{cols}_{int(subtract)}")


def horner_window(n: int, m: int, gain: bool = True):
    """One step of a Horner window sum on floats, unrolled per size as :func:`affine`.

    ``H`` is the sum ``sum_j E^(jb - j) G u_j`` (n floats) over a window that gains
    ``u_in`` at its end and loses ``u_out`` at its start (zeros when nothing leaves);
    ``T`` is the flat row-major table of E (n x n), G (n x m), minus the leaving column
    E^r G (n x m) and, with ``gain``, a gain K (m x n). ``H' = E H + G u_in - E^r G
    u_out``, each row summed left to right (as :class:`SlidingSum` on arrays).

    Without ``gain``: ``f(T, H, u_in, u_out) -> (H', H')``. With ``gain``: ``f(T, H,
    u_in, u_out, R, X) -> (H', y)`` with ``y = [K P; P]`` and ``P = R X + H'`` for the n x n
    matrix R (row-major) and n floats X: u_k = K P and the prediction of a predictor
    whose window sum is H', in one call; each row of R X is summed left to right and
    then added to its entry of H', as :func:`affine` (R, X, H') would, and so is K P.
    """
    return _horner_window(operator.index(n), operator.index(m), bool(gain))


@functools.cache
def _horner_window(n: int, m: int, gain: bool):
    lines = []
    for r in range(n):
        terms = [f"T[{r * n + c}] * H[{c}]" for c in range(n)]
        terms += [f"T[{n * n + r * m + d}] * a[{d}]" for d in range(m)]
        terms += [f"T[{n * n + n * m + r * m + d}] * b[{d}]" for d in range(m)]
        lines.append(f"    h{r} = " + " + ".join(terms))
    state = f"[{', '.join(f'h{c}' for c in range(n))}]"
    if gain:
        lines += [f"    p{i} = " + " + ".join(f"R[{i * n + j}] * X[{j}]" for j in range(n))
                  + f" + h{i}" for i in range(n)]
        top = [" + ".join(f"T[{n * n + 2 * n * m + r * n + c}] * p{c}" for c in range(n))
               for r in range(m)]
        y = ", ".join(top + [f"p{i}" for i in range(n)])
        text = ("def f(T, H, a, b, R, X):\n" + "\n".join(lines)
                + f"\n    return {state}, [{y}]")
    else:
        text = ("def f(T, H, a, b):\n" + "\n".join(lines)
                + f"\n    H = {state}\n    return H, H")
    return _generated(text, f"_horner_{n}_{m}_{int(gain)}")


def two_segments(n: int, m: int):
    """``f(C, b, H1, T, H2, a, R1, X, R2, K) -> (H1', H2', [u; P])``: a step of a horizon
    of two segments on floats, unrolled per size as :func:`affine`.

    The first segment's window sum loses a term, ``H1' = H1 - C b`` (C: n x m); the last
    one's gains one, ``H2' = E H2 + G a`` (T: E then G, row-major, as the first
    n (n + m) entries of a :func:`horner_window` table); then ``P = R2 (R1 X + H1') +
    H2'`` and ``u = K P`` (R1, R2: n x n, K: m x n). Each sum is taken left to right, as
    :func:`affine` takes it.
    """
    return _two_segments(operator.index(n), operator.index(m))


@functools.cache
def _two_segments(n: int, m: int):
    lines = []
    for r in range(n):
        lines.append(f"    g{r} = H1[{r}] - ("
                     + " + ".join(f"C[{r * m + d}] * b[{d}]" for d in range(m)) + ")")
        lines.append(f"    h{r} = " + " + ".join(
            [f"T[{r * n + c}] * H2[{c}]" for c in range(n)]
            + [f"T[{n * n + r * m + d}] * a[{d}]" for d in range(m)]))
    for r in range(n):
        lines.append(f"    p{r} = " + " + ".join(f"R1[{r * n + c}] * X[{c}]" for c in range(n))
                     + f" + g{r}")
    for r in range(n):
        lines.append(f"    q{r} = " + " + ".join(f"R2[{r * n + c}] * p{c}" for c in range(n))
                     + f" + h{r}")
    top = [" + ".join(f"K[{r * n + c}] * q{c}" for c in range(n)) for r in range(m)]
    ends = ", ".join(f"[{', '.join(f'{v}{c}' for c in range(n))}]" for v in "gh")
    text = ("def f(C, b, H1, T, H2, a, R1, X, R2, K):\n" + "\n".join(lines)
            + f"\n    return {ends}, [{', '.join(top + [f'q{c}' for c in range(n)])}]")
    return _generated(text, f"_two_segments_{n}_{m}")


def __getattr__(name: str):
    """``_affine_R_C_S``: :func:`affine` (R, C, bool(S)), ``_horner_N_M_G``:
    :func:`horner_window` (N, M, bool(G)) and ``_two_segments_N_M``: :func:`two_segments`
    (N, M), for unpickling a float step."""
    parts = name.split("_")
    if (len(parts) == 5 and parts[:2] == ["", "affine"] and parts[4] in ("0", "1")
            and all(p.isascii() and p.isdigit() for p in parts[2:4])):
        return _affine(int(parts[2]), int(parts[3]), parts[4] == "1")
    if (len(parts) == 5 and parts[:2] == ["", "horner"] and parts[4] in ("0", "1")
            and all(p.isascii() and p.isdigit() for p in parts[2:4])):
        return _horner_window(int(parts[2]), int(parts[3]), parts[4] == "1")
    if (len(parts) == 5 and parts[:3] == ["", "two", "segments"]
            and all(p.isascii() and p.isdigit() for p in parts[3:5])):
        return _two_segments(int(parts[3]), int(parts[4]))
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
