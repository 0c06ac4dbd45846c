"""SimulationResult: the cost J (141) both ways, files, plot."""

import math

import numpy as np
import pytest
from oracles import zoh
from scipy.integrate import simpson

from orchestrator.results import SimulationResult, state_gramian
from swdelay.errors import ConfigurationError

A = np.array([[[0.0, 1.0], [-2.0, -0.3]], [[0.1, 1.0], [-1.0, 0.2]]])
B = np.array([[[0.0], [1.0]], [[0.5], [1.0]]])


def _held_run(D, h=0.05, K=60, seed=0):
    """x_k of the exact plant with inputs u_k applied on [t_k + D, t_{k+1} + D)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(K + 1, 1))
    sigma = np.where(np.arange(K + 1) < K // 2, 1, 2)
    u_hist = np.array([0.3])
    N = math.floor(D / h + 1e-9)
    delta = D - N * h

    def applied(j):
        return u_hist if j < 0 else u[j]

    x = np.zeros((K + 1, 2))
    x[0] = [1.0, -0.5]
    dense_t, dense_y = [], []
    for k in range(K):
        a, b = A[sigma[k] - 1], B[sigma[k] - 1]
        segments = [(delta, applied(k - N - 1)), (h - delta, applied(k - N))]
        xs, t0 = x[k], k * h
        for length, v in segments:
            if length <= 1e-12:
                continue
            for s in np.linspace(0, length, 41):
                Phi, Gam = zoh(a, b, s)
                dense_t.append(t0 + s)
                dense_y.append(np.sum((Phi @ xs + Gam @ v) ** 2))
            Phi, Gam = zoh(a, b, length)
            xs, t0 = Phi @ xs + Gam @ v, t0 + length
        x[k + 1] = xs
    t = np.arange(K + 1) * h
    res = SimulationResult.from_arrays(
        t, x, u, np.full_like(u, np.nan), sigma, np.zeros(K + 1), x.copy(),
        attrs={"h": h, "T": K * h, "plant": {"A": A.tolist(), "B": B.tolist(), "D": D,
                                            "u_history": u_hist.tolist()}})
    return res, (np.array(dense_t), np.array(dense_y)), u


def _dense_integral(t, y):
    total = 0.0
    for start in range(0, len(t), 41):
        total += simpson(y[start:start + 41], x=t[start:start + 41])
    return total


@pytest.mark.parametrize("D", [0.5, 0.52])
def test_exact_cost_matches_dense_quadrature(D):
    res, (t, y), u = _held_run(D)
    j_x, j_u = res.cost_terms("exact")
    assert j_x == pytest.approx(_dense_integral(t, y), rel=1e-9)
    assert j_u == pytest.approx(0.05 * np.sum(u[:-1] ** 2), rel=1e-12)
    assert res.cost() == pytest.approx(j_x + j_u)


def test_trapezoid_cost_is_the_published_rule():
    t = np.array([0.0, 1.0, 2.0])
    x = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    u = np.array([[3.0], [1.0], [99.0]])
    res = SimulationResult.from_arrays(t, x, u, u, [1, 1, 1], np.zeros(3), x, attrs={"h": 1.0})
    # |x|^2 = 1, 4, 2 ; |u_{k-1}|^2 = 0, 9, 1 ; trapz = (1+4)/2+(4+2)/2 + (0+9)/2+(9+1)/2
    assert res.cost("trapezoid") == pytest.approx(5.5 + 9.5)


def test_gramian_of_a_scalar_integrator():
    # x' = v: x(r) = x0 + v r, int_0^s (x0 + v r)^2 dr
    W = state_gramian(np.zeros((1, 1)), np.ones((1, 1)), 2.0)
    z = np.array([1.5, -0.7])
    assert z @ W @ z == pytest.approx(1.5**2 * 2 + 1.5 * -0.7 * 4 + 0.49 * 8 / 3)


def test_cost_errors_and_failed_runs():
    res, _, _ = _held_run(0.5)
    with pytest.raises(ConfigurationError, match="method: 'simpson'"):
        res.cost("simpson")
    bare = SimulationResult(res.df, {"h": 0.05})
    with pytest.raises(ConfigurationError, match=r"needs attrs\['plant'\]"):
        bare.cost()
    failed = SimulationResult(res.df, res.attrs, "diverged", "boom")
    assert math.isnan(failed.cost())
    assert failed.cost(partial=True) == pytest.approx(res.cost())
    with pytest.raises(ConfigurationError, match="status"):
        SimulationResult(res.df, {}, "crashed")


def test_parquet_round_trip_keeps_attrs_status_and_message(tmp_path):
    res, _, _ = _held_run(0.5)
    res.status, res.message = "timeout", "late"
    path = res.to_parquet(tmp_path / "run.parquet")
    back = SimulationResult.read_parquet(path)
    assert back.status == "timeout" and back.message == "late"
    assert back.attrs == res.attrs
    assert list(back.df.columns) == list(res.df.columns)
    np.testing.assert_array_equal(back.df.to_numpy(), res.df.to_numpy())
    assert back.df["sigma"].dtype == np.int16


def test_csv_uses_the_cross_check_layout(tmp_path):
    res, _, _ = _held_run(0.5)
    text = res.to_csv()
    header = text.splitlines()[0]
    assert header.startswith('"time","x[1]","x[2]","u[1]","u_delayed[1]","sigma","tau"')
    first = text.splitlines()[1].split(",")
    assert first[0] == "0" and float(first[1]) == 1.0
    res.to_csv(tmp_path / "run.csv")
    assert (tmp_path / "run.csv").read_text() == text


def test_plot_returns_a_figure_with_three_axes():
    res, _, _ = _held_run(0.5)
    fig = res.plot()
    assert len(fig.axes) == 4          # states, inputs, sigma and its tau twin
    assert "ok" in fig._suptitle.get_text()


def test_read_parquet_with_pandas_shows_the_metadata_in_df_attrs(tmp_path):
    import pandas as pd

    res, _, _ = _held_run(0.5)
    res.message = "note"
    path = res.to_parquet(tmp_path / "run.parquet")
    df = pd.read_parquet(path)
    assert df.attrs["h"] == res.attrs["h"]
    assert df.attrs["plant"]["D"] == res.attrs["plant"]["D"]
    assert df.attrs["status"] == "ok" and df.attrs["message"] == "note"
    back = SimulationResult.read_parquet(path)
    assert back.attrs == res.attrs and back.message == "note" and back.df.attrs == {}


def test_files_of_the_old_layout_still_read(tmp_path):
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    res, _, _ = _held_run(0.5)
    table = pa.Table.from_pandas(res.df, preserve_index=False)
    meta = {b"swdelay": json.dumps({"attrs": {"h": 0.05}, "status": "diverged",
                                    "message": "old"})}
    pq.write_table(table.replace_schema_metadata(meta), tmp_path / "old.parquet")
    back = SimulationResult.read_parquet(tmp_path / "old.parquet")
    assert (back.attrs, back.status, back.message) == ({"h": 0.05}, "diverged", "old")


def _norm_run(rate, T=40.0, h=0.01, status="ok"):
    import pandas as pd

    t = np.arange(int(round(T / h)) + 1) * h
    r = np.exp(rate * t)
    df = pd.DataFrame({"time": t, "x[1]": 0.6 * r, "x[2]": 0.8 * r})
    return SimulationResult(df, {"T": T}, status)


@pytest.mark.parametrize(("rate", "stable"), [(-0.2, True), (0.05, False), (-0.01, False)])
def test_stability_reports_the_verdict_the_decay_ratio_and_the_norms(rate, stable):
    v = _norm_run(rate).stability()
    # |x(t)| = e^{rate t}: windows [10, 20] and [30, 40], maxima at their ends/starts
    expected = math.exp(rate * 20) if rate < 0 else math.exp(rate * 20)
    assert v["decay_ratio"] == pytest.approx(expected, rel=1e-9)
    assert v["stable"] is stable and v["threshold"] == 0.5
    assert v["x_T_norm"] == pytest.approx(math.exp(rate * 40))
    assert v["max_x_norm"] == pytest.approx(max(1.0, math.exp(rate * 40)))


def test_a_failed_run_is_never_stable():
    v = _norm_run(-1.0, status="diverged").stability()
    assert not v["stable"] and v["decay_ratio"] == math.inf
    assert _norm_run(-0.05).stability(threshold=0.9)["stable"]


def test_a_horizon_of_a_few_steps_has_no_decay_ratio_and_no_stable_verdict():
    """T = one step leaves [T/4, T/2] without a grid point: NaN, not a crash."""
    v = _norm_run(-1.0, T=0.01).stability()
    assert math.isnan(v["decay_ratio"]) and v["stable"] is False
    for T, ratio in ((0.02, math.exp(-0.01)), (0.04, math.exp(-0.02))):
        # 3 and 5 rows: each window holds a grid point, |x| = e^{-t}
        assert _norm_run(-1.0, T=T).stability()["decay_ratio"] == pytest.approx(ratio)


def test_the_decay_ratio_of_a_run_from_t0_uses_its_own_horizon():
    """The windows [T/4, T/2] and [3T/4, T] are measured from the run's t0: the same
    trajectory recorded from t0 = 15 has the same ratio (it took absolute times: e^-3
    against e^-4 here)."""
    import pandas as pd

    base = _norm_run(-0.2)
    shifted = base.df.copy()
    shifted["time"] = shifted["time"] + 15.0
    moved = SimulationResult(pd.DataFrame(shifted), {"T": 40.0}, "ok")
    assert moved.stability()["decay_ratio"] == pytest.approx(base.stability()["decay_ratio"],
                                                             rel=1e-12)
    assert moved.stability()["stable"]
