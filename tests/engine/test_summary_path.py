"""The summary path of a batch record reads the recorded arrays, never the DataFrame.

Oracle: the same result's DataFrame (``result.df``, made on first access): x, u, time and
sigma read before it exists equal its columns, and J by both quadratures, the decay
ratio and the verdict computed from the arrays equal those computed after it exists.
"""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.results import SimulationResult, decay_ratio, is_stable, state_norms
from swdelay.errors import ConfigurationError


def _result():
    rng = np.random.default_rng(3)
    K = 400
    t = np.arange(K + 1) * 0.01
    x = rng.standard_normal((K + 1, 2)) * np.exp(-t)[:, None]
    u = rng.standard_normal((K + 1, 1))
    sigma = np.where(t < 2.0, 1, 2)
    plant = {"A": [[[0.0, 1.0], [-1.0, -0.5]], [[0.0, 1.0], [-2.0, -0.1]]],
             "B": [[[0.0], [1.0]], [[0.0], [0.5]]], "D": 0.05, "u_history": [0.0]}
    return SimulationResult.from_arrays(t, x, u, u, sigma, np.zeros(K + 1), x,
                                        attrs={"h": 0.01, "T": 4.0, "plant": plant})


def test_views_before_the_dataframe_equal_its_columns():
    res = _result()
    before = {"x": res.x.copy(), "u": res.u.copy(), "time": res.time.copy(),
              "sigma": res.sigma.copy(), "rows": res.n_rows}
    J = (res.cost("exact"), res.cost("trapezoid"))
    ratio = decay_ratio(res.time, res.x, 4.0, norms=state_norms(res.x))
    assert res._df is None                  # nothing above built the DataFrame
    df = res.df
    assert np.array_equal(before["x"], df[["x[1]", "x[2]"]].to_numpy())
    assert np.array_equal(before["u"], df[["u[1]"]].to_numpy())
    assert np.array_equal(before["time"], df["time"].to_numpy())
    assert np.array_equal(before["sigma"], df["sigma"].to_numpy())
    assert before["rows"] == len(df) == res.n_rows
    assert (res.cost("exact"), res.cost("trapezoid")) == J
    assert decay_ratio(res.time, res.x, 4.0) == ratio
    assert is_stable(res.time, res.x, 4.0) == (ratio < 0.5)


def test_recorded_arrays_are_read_only_and_a_result_needs_data():
    res = _result()
    with pytest.raises(ValueError, match="read-only"):
        res.x[0, 0] = 1.0
    with pytest.raises(ConfigurationError, match="give df or arrays"):
        SimulationResult()
