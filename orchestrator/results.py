"""Simulation results: the recorded closed loop as a DataFrame, its metadata and the cost J.

Row k of :attr:`SimulationResult.df` belongs to the grid point t_k = k h, k = 0 .. K
(K = T / h). ``x[i]``, ``u_delayed[i]`` are read from the FMU at t_k, before the step;
``sigma`` is the mode on [t_k, t_{k+1}); ``u[i]`` is the control u_k the controller
returned at t_k (held by the FMU on [t_k, t_{k+1})); ``tau`` and ``P[i]`` are the
controller's tau(t_k) and its prediction of x(t_k + D_c) at that call. On the last row
(t_K = T) the controller is called once more, so ``u``, ``tau`` and ``P`` hold the values it
would apply from T on; that control never acts on [0, T] and no cost uses it.
"""

from __future__ import annotations

import csv
import io
import json
import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.linalg import expm

from swdelay.errors import ConfigurationError
from swdelay.linalg import zoh

STATUSES = ("ok", "diverged", "fmu_error", "timeout")
#: Schema metadata key under which pandas keeps ``DataFrame.attrs`` in Parquet files (so
#: ``pd.read_parquet(path).attrs`` shows the metadata).
_PANDAS_ATTRS_KEY = b"PANDAS_ATTRS"
#: Key of the files written before metadata moved to ``df.attrs`` (still read).
_LEGACY_META_KEY = b"swdelay"


def state_names(n: int) -> list[str]:
    """``['x[1]', ..., 'x[n]']``."""
    return [f"x[{i + 1}]" for i in range(n)]


def input_names(m: int, prefix: str = "u") -> list[str]:
    """``['u[1]', ..., 'u[m]']`` (or another prefix such as ``u_delayed``)."""
    return [f"{prefix}[{i + 1}]" for i in range(m)]


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def to_jsonable(obj):
    """Return ``obj`` with NumPy arrays and scalars turned into plain Python values."""
    return json.loads(json.dumps(obj, default=_json_default))


class SimulationResult:
    """The outcome of one closed-loop run.

    Attributes
    ----------
    df : pandas.DataFrame
        Columns ``time``, ``x[i]``, ``u[i]``, ``u_delayed[i]``, ``sigma``, ``tau``, ``P[i]``,
        one row per grid point (see the module docstring for the exact meaning of each row).
        A failed run keeps the rows recorded before the failure. A result made by
        :meth:`from_arrays` builds it on first access, so that what reads only the views
        below (a batch's summary record) never pays for it.
    attrs : dict
        JSON-serialisable metadata: ``h``, ``T``, ``D``, ``plant`` (``A``, ``B``, ``D``,
        ``u_history`` when known), ``controller`` (its ``describe()``), ``scenario``,
        ``fmu_sha256``, ``versions``, ``start_values``, ``wall_time_s``.
    status : str
        One of ``"ok"``, ``"diverged"``, ``"fmu_error"``, ``"timeout"``.
    message : str
        Why the run stopped early (empty when ``status == "ok"``).
    """

    def __init__(self, df: pd.DataFrame | None = None, attrs: dict | None = None,
                 status: str = "ok", message: str = "", *, arrays: dict | None = None):
        if status not in STATUSES:
            raise ConfigurationError(f"status: {status!r} is not one of {STATUSES}")
        if (df is None) == (arrays is None):
            raise ConfigurationError("SimulationResult: give df or arrays (not both)")
        self._df, self._arrays = df, arrays
        self.attrs = {} if attrs is None else attrs
        self.status, self.message = status, message

    def __repr__(self) -> str:
        return f"SimulationResult({self.summary()!r})"

    # -- construction -----------------------------------------------------------------

    @classmethod
    def from_arrays(cls, time, x, u, u_delayed, sigma, tau, P, *, attrs=None,
                    status="ok", message="") -> SimulationResult:
        """Build a result from recorded arrays (rows = grid points, ``x`` shape (K+1, n)).

        The arrays are kept read-only, as recorded; :attr:`df` is made from them on first
        access (and from then on the views read the DataFrame).
        """
        arrays = {"time": np.asarray(time, dtype=float), "x": np.asarray(x, dtype=float),
                  "u": np.asarray(u, dtype=float),
                  "u_delayed": np.asarray(u_delayed, dtype=float),
                  "sigma": np.asarray(sigma, dtype=np.int16), "tau": np.asarray(tau, dtype=float),
                  "P": np.asarray(P, dtype=float)}
        for arr in arrays.values():
            arr.flags.writeable = False
        return cls(attrs=dict(attrs or {}), status=status, message=message, arrays=arrays)

    @property
    def df(self) -> pd.DataFrame:
        """The recording as a DataFrame (see the class docstring)."""
        if self._df is None:
            a = self._arrays
            n, m = a["x"].shape[1], a["u"].shape[1]
            data = {"time": a["time"]}
            data.update(zip(state_names(n), a["x"].T))
            data.update(zip(input_names(m), a["u"].T))
            data.update(zip(input_names(m, "u_delayed"), a["u_delayed"].T))
            data["sigma"] = a["sigma"]
            data["tau"] = a["tau"]
            data.update(zip(input_names(n, "P"), a["P"].T))
            self._df, self._arrays = pd.DataFrame(data), None
        return self._df

    # -- views ------------------------------------------------------------------------

    @property
    def n_rows(self) -> int:
        """Rows recorded (``len(df)``, without making the DataFrame)."""
        return len(self._arrays["time"]) if self._df is None else len(self._df)

    @property
    def ok(self) -> bool:
        """True when the run reached T without error."""
        return self.status == "ok"

    @property
    def x(self) -> np.ndarray:
        """States x(t_k), shape (rows, n)."""
        if self._df is None:
            return self._arrays["x"]
        return self.df[[c for c in self.df.columns if c.startswith("x[")]].to_numpy()

    @property
    def u(self) -> np.ndarray:
        """Commanded controls u_k, shape (rows, m)."""
        if self._df is None:
            return self._arrays["u"]
        return self.df[[c for c in self.df.columns if c.startswith("u[")]].to_numpy()

    @property
    def time(self) -> np.ndarray:
        """Grid points t_k."""
        return self._arrays["time"] if self._df is None else self.df["time"].to_numpy()

    @property
    def sigma(self) -> np.ndarray:
        """Modes sigma_k."""
        return self._arrays["sigma"] if self._df is None else self.df["sigma"].to_numpy()

    def stability(self, threshold: float | None = None) -> dict:
        """The stability verdict of :func:`is_stable` with the numbers behind it.

        Parameters
        ----------
        threshold : float, optional
            Largest decay ratio called stable (default :data:`STABLE_DECAY_RATIO`).

        Returns
        -------
        dict
            ``stable`` (bool: reached T and decay ratio below the threshold),
            ``decay_ratio`` (:func:`decay_ratio`, ``inf`` for a run that stopped early),
            ``threshold``, ``T``, ``x_T_norm`` (|x| at the last recorded row) and
            ``max_x_norm`` (max |x| over the recorded rows).
        """
        threshold = STABLE_DECAY_RATIO if threshold is None else float(threshold)
        T = float(self.attrs.get("T", self.time[-1] if self.n_rows else math.nan))
        norm = np.linalg.norm(self.x, axis=1) if self.n_rows else np.array([math.nan])
        ratio = decay_ratio(self.time, self.x, T) if self.ok else math.inf
        return {"stable": bool(self.ok and is_stable(self.time, self.x, T, threshold)),
                "decay_ratio": float(ratio), "threshold": threshold, "T": T,
                "x_T_norm": float(norm[-1]), "max_x_norm": float(np.nanmax(norm))}

    def summary(self) -> str:
        """One line: status, rows, final time, final |x| and J (when ok)."""
        x_end = float(np.linalg.norm(self.x[-1])) if self.n_rows else math.nan
        j = f", J = {self.cost():.6g}" if self.ok and "plant" in self.attrs else ""
        t_end = self.time[-1] if self.n_rows else math.nan
        text = f"{self.status}: {self.n_rows} rows to t = {t_end:g}, |x(end)| = {x_end:.3g}{j}"
        return text + (f" ({self.message})" if self.message else "")

    # -- cost J (141) -----------------------------------------------------------------

    def cost(self, method: str = "exact", *, partial: bool = False) -> float:
        """Return J = int_0^T |X(t)|^2 + |U(t)|^2 dt, the performance index (141).

        Parameters
        ----------
        method : {"exact", "trapezoid"}
            ``"exact"``: U(t) = u_k on [t_k, t_{k+1}), so int |U|^2 = h sum_k |u_k|^2, and
            int |X|^2 is exact between grid points for the exact-ZOH plant: from x_k, with
            mode sigma_k and the delayed input applied on the interval (the input
            u_{k-N} on [t_k + delta, t_{k+1}) and u_{k-N-1} before, D = N h + delta), by the
            Van Loan integral  int_0^s e^{M^T r} C^T C e^{M r} dr, M = [[A, B], [0, 0]].
            It needs ``attrs["plant"]`` (A, B, D, u_history); with the Euler plant it
            still integrates the exact dynamics from each recorded x_k (a consistent
            measure, not the Euler trajectory's own integral). ``"trapezoid"``: the published
            rule, trapz over t_0..t_K of |x_k|^2 + |u_{k-1}|^2 with u_{-1} = 0.
        partial : bool
            Evaluate a failed run over its recorded rows instead of returning NaN.

        Returns
        -------
        float
            J; NaN for a run that did not finish unless ``partial``.
        """
        if not self.ok and not partial:
            return math.nan
        j_x, j_u = self.cost_terms(method)
        return j_x + j_u

    def cost_terms(self, method: str = "exact") -> tuple[float, float]:
        """Return (int |X|^2, int |U|^2) as used by :meth:`cost`."""
        if method == "trapezoid":
            return _trapezoid_terms(self.time, self.x, self.u)
        if method == "exact":
            return _exact_terms(self.time, self.x, self.u, self.sigma,
                                _plant_attrs(self.attrs), float(self.attrs["h"]))
        raise ConfigurationError(f"method: {method!r} is not 'exact' or 'trapezoid'")

    # -- files ------------------------------------------------------------------------

    def to_parquet(self, path) -> Path:
        """Write the DataFrame with its metadata in ``df.attrs``, the pandas convention.

        ``pd.read_parquet(path).attrs`` is then ``{**attrs, "status": ..., "message": ...}``
        (pyarrow keeps ``DataFrame.attrs`` as JSON under the schema metadata key
        ``PANDAS_ATTRS``); :meth:`read_parquet` splits it back.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        meta_attrs = to_jsonable({**self.attrs, "status": self.status, "message": self.message})
        table = pa.Table.from_pandas(self.df, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[_PANDAS_ATTRS_KEY] = json.dumps(meta_attrs)
        pq.write_table(table.replace_schema_metadata(meta), path)
        return Path(path)

    @classmethod
    def read_parquet(cls, path) -> SimulationResult:
        """Read a file written by :meth:`to_parquet`, restoring attrs, status and message."""
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        schema_meta = table.schema.metadata or {}
        df = table.to_pandas()
        df.attrs = {}
        if _PANDAS_ATTRS_KEY in schema_meta:
            attrs = json.loads(schema_meta[_PANDAS_ATTRS_KEY])
            status, message = attrs.pop("status", "ok"), attrs.pop("message", "")
            return cls(df, attrs, status, message)
        legacy = json.loads(schema_meta.get(_LEGACY_META_KEY, b"{}"))
        return cls(df, legacy.get("attrs", {}), legacy.get("status", "ok"),
                   legacy.get("message", ""))

    def to_csv(self, path=None) -> str | None:
        """Write the FMI cross-check layout: ``time`` first, quoted header names, no index.

        Returns the text when ``path`` is None.
        """
        buf = io.StringIO()
        csv.writer(buf, quoting=csv.QUOTE_ALL, lineterminator="\n").writerow(self.df.columns)
        self.df.to_csv(buf, index=False, header=False, float_format="%.17g",
                       lineterminator="\n")
        if path is None:
            return buf.getvalue()
        Path(path).write_text(buf.getvalue())
        return None

    def plot(self, title: str | None = None):
        """Plot states (with the prediction dashed), inputs, and sigma with tau.

        Returns
        -------
        matplotlib.figure.Figure
            A figure not attached to pyplot; save it with ``fig.savefig("run.png")``.
        """
        from matplotlib.figure import Figure

        fig = Figure(figsize=(8, 7), layout="constrained")
        ax_x, ax_u, ax_s = fig.subplots(3, 1, sharex=True)
        t = self.time
        for col in (c for c in self.df.columns if c.startswith("x[")):
            ax_x.plot(t, self.df[col], label=col)
        ax_x.set_ylabel("state")
        for col in (c for c in self.df.columns if c.startswith("u")):
            ax_u.plot(t, self.df[col], label=col, ls="--" if "delayed" in col else "-")
        ax_u.set_ylabel("input")
        ax_s.step(t, self.df["sigma"], where="post", label="sigma")
        ax_s.set_ylabel("sigma")
        if len(self.df):
            ax_s.set_yticks(range(1, int(self.df["sigma"].max()) + 1))
        ax_tau = ax_s.twinx()
        ax_tau.plot(t, self.df["tau"], color="tab:red", lw=0.8, label="tau")
        ax_tau.set_ylabel("tau")
        ax_s.set_xlabel("time")
        for ax in (ax_x, ax_u):
            ax.legend(loc="upper right", fontsize="small")
            ax.grid(True, alpha=0.3)
        name = self.attrs.get("controller", {}).get("name", "run")
        fig.suptitle(title or f"{name} ({self.status})")
        return fig


def _trapz(y, t) -> float:
    """The trapezoid rule (MATLAB ``trapz``), written out to work with any NumPy."""
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _trapezoid_terms(t, x, u, x_squared=None) -> tuple[float, float]:
    u_prev = np.vstack([np.zeros((1, u.shape[1])), u[:-1]])
    x_squared = squared_norms(x) if x_squared is None else x_squared
    return (float(_trapz(x_squared, t)),
            float(_trapz(squared_norms(u_prev), t)))


def trapezoid_cost(t, x, u, x_squared=None) -> float:
    """J (141) by the published trapezoid rule, as ``SimulationResult.cost("trapezoid")``.

    ``x_squared`` is :func:`squared_norms` of ``x`` when the caller has it already (a batch
    record computes it once for the norms and this integral).
    """
    j_x, j_u = _trapezoid_terms(t, x, u, x_squared)
    return j_x + j_u


def _plant_attrs(attrs: dict):
    plant = attrs.get("plant")
    if not plant or "A" not in plant or "B" not in plant or "D" not in plant:
        raise ConfigurationError("cost(method='exact') needs attrs['plant'] with A, B and D "
                                 "(the mode matrices and delay); use method='trapezoid'")
    A = np.asarray(plant["A"], dtype=float)
    B = np.asarray(plant["B"], dtype=float)
    u_hist = np.asarray(plant.get("u_history") or np.zeros(B.shape[2]), dtype=float)
    return A, B, float(plant["D"]), u_hist


@lru_cache(maxsize=256)
def _gram_cached(a_bytes: bytes, b_bytes: bytes, n: int, m: int, s: float) -> np.ndarray:
    A = np.frombuffer(a_bytes).reshape(n, n)
    B = np.frombuffer(b_bytes).reshape(n, m)
    return state_gramian(A, B, s)


def state_gramian(A, B, s: float) -> np.ndarray:
    """W(s) with int_0^s |x(r)|^2 dr = z^T W(s) z, z = [x(0); v], v held (Van Loan 1978).

    x(r) = e^{A r} x(0) + int_0^r e^{A q} dq B v, i.e. z' = M z with M = [[A, B], [0, 0]];
    with C = [I, 0], expm([[-M^T, C^T C], [0, M]] s) = [[., F12], [0, F22]] and
    W(s) = F22^T F12.
    """
    n, m = B.shape
    size = n + m
    M = np.zeros((size, size))
    M[:n, :n], M[:n, n:] = A, B
    CtC = np.zeros((size, size))
    CtC[:n, :n] = np.eye(n)
    H = np.block([[-M.T, CtC], [np.zeros((size, size)), M]]) * s
    E = expm(H)
    W = E[size:, size:].T @ E[:size, size:]
    return 0.5 * (W + W.T)


def _exact_terms(t, x, u, sigma, plant, h) -> tuple[float, float]:
    A, B, D, u_hist = plant
    K = len(t) - 1
    j_u = h * float(np.sum(u[:K] ** 2))
    N = math.floor(D / h + 1e-9)
    delta = D - N * h
    delta = 0.0 if delta < 1e-9 * h else delta
    padded = np.vstack([np.tile(u_hist, (N + 1, 1)), u[:K]])   # padded[j + N + 1] = u_j
    late = padded[1:K + 1]                   # u_{k-N} acts on [t_k + delta, t_{k+1})
    early = padded[:K]                       # u_{k-N-1} acts on [t_k, t_k + delta)
    modes = np.asarray(sigma[:K], dtype=np.intp)
    j_x = 0.0
    for mode in np.flatnonzero(np.bincount(modes)):
        rows = np.flatnonzero(modes == mode)
        Ai, Bi = np.ascontiguousarray(A[mode - 1]), np.ascontiguousarray(B[mode - 1])
        xk = x[rows]
        if delta > 0:
            j_x += _segment_integral(Ai, Bi, xk, early[rows], delta)
            Phi, Gam = zoh(Ai, Bi, delta)
            xk = xk @ Phi.T + early[rows] @ Gam.T
        j_x += _segment_integral(Ai, Bi, xk, late[rows], h - delta)
    return j_x, j_u


def _segment_integral(A, B, x0, v, s) -> float:
    W = _gram_cached(A.tobytes(), B.tobytes(), A.shape[0], B.shape[1], float(s))
    z = np.hstack([x0, v])
    return float(np.sum((z @ W) * z))


#: Below this many terms NumPy's add.reduce sums left to right (no pairwise blocks).
_SEQUENTIAL_SUM = 8


def squared_norms(x: np.ndarray) -> np.ndarray:
    """|x_k|^2 of every row: ``np.sum(x * x, axis=1)``, the integrand of the trapezoid J."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] >= _SEQUENTIAL_SUM or x.shape[1] == 0:
        return np.sum(x * x, axis=1)
    # NumPy sums fewer than 8 entries left to right: column by column is the same number,
    # bit for bit, without the slow reduction over a short inner axis (20 vs 200 us)
    out = x[:, 0] * x[:, 0]
    for j in range(1, x.shape[1]):
        out += x[:, j] * x[:, j]
    return out


def state_norms(x: np.ndarray, *, squared: np.ndarray | None = None) -> np.ndarray:
    """|x_k| of every row (the Euclidean norm, as ``np.linalg.norm(x, axis=1)``).

    ``np.linalg.norm`` of a real array along an axis is ``sqrt(add.reduce(x * x))``, so
    ``sqrt`` of :func:`squared_norms` (passed as ``squared`` when the caller has it) is the
    same number bit for bit (``tests/engine/test_record_path.py``).
    """
    return np.sqrt(squared_norms(x) if squared is None else squared)


def decay_ratio(time: np.ndarray, x: np.ndarray, T: float | None = None, *,
                norms: np.ndarray | None = None) -> float:
    """Growth of the state norm over the second half of the horizon.

    ``max |x(t)|`` over [3T/4, T] divided by ``max |x(t)|`` over [T/4, T/2].

    For the linear closed loop, |x(t)| ~ c e^{lambda t} once the initial transient has
    passed, so the ratio is about e^{lambda T/2}: below 1 for a decaying and above 1 for a
    growing state. Taking maxima over windows of T/4 (many switching intervals, longer than
    the oscillation periods of the loop) keeps oscillations and single switches from
    deciding it, and skipping [0, T/4] keeps the initial transient out.

    Parameters
    ----------
    time : ndarray, shape (K+1,)
        The grid from the run's t0 (the windows are measured from ``time[0]``).
    x : ndarray, shape (K+1, n)
    T : float, optional
        The length of the horizon the run was meant to reach (default: the last time
        minus the first).
    norms : ndarray, shape (K+1,), optional
        :func:`state_norms` of ``x`` when the caller has them already.

    Returns
    -------
    float
        The ratio; ``inf`` when the run stopped before T; NaN when a window holds no
        grid point (T shorter than about 4 steps: no verdict).
    """
    if len(time) == 0:
        return math.inf
    time = time - time[0]               # windows of the run's own horizon, from its t0
    T = float(time[-1]) if T is None else T
    if time[-1] < T * (1 - 1e-9):
        return math.inf
    norm = state_norms(x) if norms is None else norms
    early, late = norm[(time >= T / 4) & (time <= T / 2)], norm[time >= 3 * T / 4]
    if not early.size or not late.size:     # a horizon of a few steps: nothing to compare
        return math.nan
    early, late = early.max(), late.max()
    if not np.isfinite(late):
        return math.inf
    return float(late / early) if early > 0 else 0.0


#: Default threshold of :func:`is_stable`: the state norm must at least halve between the
#: second quarter and the last quarter of the horizon. A ratio between 0.5 and 1 is a loop
#: that decays too slowly to be told from a marginal one on that horizon.
STABLE_DECAY_RATIO = 0.5


def is_stable(time: np.ndarray, x: np.ndarray, T: float | None = None,
              threshold: float = STABLE_DECAY_RATIO, *, norms: np.ndarray | None = None,
              ratio: float | None = None) -> bool:
    """The project's one finite-horizon stability verdict.

    A run is called stable when it reached T and ``decay_ratio(time, x, T) < threshold``
    (see :func:`decay_ratio`). Every command that prints or stores a verdict (simulate,
    batches, summarize, reproduce) uses this function and names the threshold.

    Parameters
    ----------
    time, x, T
        As for :func:`decay_ratio`.
    threshold : float
        Largest decay ratio still called stable (default :data:`STABLE_DECAY_RATIO`).
    norms : ndarray, optional
        As for :func:`decay_ratio`.
    ratio : float, optional
        ``decay_ratio(time, x, T)`` when the caller has it already.

    Returns
    -------
    bool
    """
    ratio = decay_ratio(time, x, T, norms=norms) if ratio is None else ratio
    return bool(ratio < threshold)
