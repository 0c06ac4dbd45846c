"""Smoke test of benchmarks/: the quick run prints one table with ratio columns.

Nothing here asserts on wall-clock times: the machine is shared and the numbers move. The
naive baseline is checked against the published-algorithm oracle, since every ratio in
the table is measured against it.
"""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:   # benchmarks/ is not part of the installed package
    sys.path.insert(0, str(ROOT))

from benchmarks.naive import (  # noqa: E402
    literal_power_sum,
    power_chunks,
    power_sum,
    simulate_naive,
)
from orchestrator.published import simulate_published  # noqa: E402

RATIO = re.compile(r"^\d[\d,]*(\.\d+)?x$")


@pytest.fixture(scope="module")
def quick_output():
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick"],
                          capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def table_rows(text):
    lines = [line for line in text.splitlines() if line.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = [dict(zip(header, (c.strip() for c in line.strip("|").split("|"))))
            for line in lines[2:]]
    return header, rows


def test_quick_run_prints_one_table_with_ratio_columns(quick_output):
    header, rows = table_rows(quick_output)
    assert header == ["measurement", "case", "ours", "naive", "naive/ours", "target", "status"]
    assert sum(1 for line in quick_output.splitlines() if line.startswith("|--")) == 1
    ratios = [r["naive/ours"] for r in rows if r["naive/ours"]]
    assert ratios and all(RATIO.match(r) for r in ratios), ratios


def test_quick_run_covers_every_measurement(quick_output):
    _, rows = table_rows(quick_output)
    names = " ".join(r["measurement"] for r in rows)
    for what in ("U1 alone", "U2 alone", "exact alone", "co-sim step", "doStep",
                 "Monte Carlo"):
        assert what in names, (what, quick_output)
    assert all(r["status"] in ("", "met", "MISSED") for r in rows)
    assert "not measured" not in quick_output


def paper_like(N=20, steps=150, seed=0):
    A = np.array([[[1, 1], [1, 2]], [[0.97, 1.15], [1.06, 2.09]], [[1.08, 1.2], [1.14, 2.13]]])
    B = np.array([[[0], [1]], [[0], [1.05]], [[0], [1.1]]])
    K = np.array([[[-13.0, -8.0]], [[-10.77424431, -7.67619048]],
                  [[-10.55636364, -7.46363636]]])
    averages = dict(A_bar=A.mean(axis=0), B_bar=B.mean(axis=0), K_bar=K.mean(axis=0))
    rng = np.random.default_rng(seed)
    sigma = np.repeat(rng.integers(1, 4, size=steps // 10 + N), 11)
    return A, B, K, sigma, averages


@pytest.mark.parametrize("controller", ["U1", "U2", "exact"])
def test_naive_baseline_reproduces_the_published_oracle(controller, monkeypatch):
    """Same algorithm, no caching: trajectories agree to rounding, chunked stacks too."""
    import benchmarks.naive as naive

    monkeypatch.setattr(naive, "CHUNK_ENTRIES", 4 * 7)   # 7 powers of a 2x2 per chunk
    A, B, K, sigma, avg = paper_like()
    h, N, steps, dwell = 1e-2, 20, 150, 9
    ref = simulate_published(A, B, K, sigma, controller=controller, D=N * h, h=h, T=steps * h,
                             tau_d=dwell * h, x0=[1.0, -1.0], **avg)
    got = simulate_naive(A, B, K, sigma, controller=controller, N=N, h=h, steps=steps,
                         dwell_steps=dwell, x0=[1.0, -1.0], **avg)
    np.testing.assert_allclose(got.u, ref.u, rtol=1e-10, atol=1e-12 * np.abs(ref.u).max())
    np.testing.assert_allclose(got.x, ref.x, rtol=1e-10, atol=1e-12)


def test_power_chunks_are_matrix_powers(monkeypatch):
    import benchmarks.naive as naive

    monkeypatch.setattr(naive, "CHUNK_ENTRIES", 9 * 4)
    phi = np.array([[0.9, 0.2, 0.0], [-0.1, 1.0, 0.3], [0.0, 0.05, 0.95]])
    got = np.concatenate([stack for _, stack in power_chunks(phi, 11)])
    want = np.stack([np.linalg.matrix_power(phi, r) for r in range(11)])
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)


def test_power_sum_weights_the_newest_input_by_the_identity():
    phi = np.array([[1.0, 0.1], [0.0, 1.0]])
    b = np.array([[0.0], [1.0]])
    window = np.array([[1.0], [2.0], [3.0]])
    power, total = power_sum(phi, b, window, exponent=5)
    want = sum(np.linalg.matrix_power(phi, 2 - q) @ b @ window[q] for q in range(3))
    np.testing.assert_allclose(total, want, rtol=1e-14)
    np.testing.assert_allclose(power, np.linalg.matrix_power(phi, 5), rtol=1e-14)


def test_literal_loop_equals_the_vectorised_sum():
    rng = np.random.default_rng(3)
    phi = np.eye(3) + 0.05 * rng.standard_normal((3, 3))
    b, window = rng.standard_normal((3, 2)), rng.standard_normal((40, 2))
    want = power_sum(phi, b, window, exponent=7)
    got = literal_power_sum(phi, b, window, exponent=7)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12)


def test_a_scaling_step_lost_in_the_noise_is_not_shown_as_a_time():
    """A compiled step is the difference of two runs' CPU times; under load it can come out
    zero or negative, which the table must not print as a time nor use in a ratio."""
    from benchmarks.measure import Results
    from benchmarks.systems import Case
    from benchmarks.targets import engine_rows, engine_scaling_rows

    results = Results()
    results.extra["scaling"] = {Case(2, 1, 3, 100): (2e-7, 1024),
                                Case(2, 1, 30, 100): (-8e-6, 2048),
                                Case(2, 1, 3, 1000): (3e-7, 4096)}
    shown = [row.ours for row in engine_rows(results)]
    assert shown == ["0.2 us; core 0.000977 MiB", "n/a (noise); core 0.00195 MiB",
                     "0.3 us; core 0.00391 MiB"]
    ratios = [(row.measurement, row.case) for row in engine_scaling_rows(results)]
    assert ratios == [("compiled U2: cost D/h x10", "n=2 m=1 p=3 D/h=100 -> D/h=1000")]


def test_the_folded_form_rows_compare_p_and_the_cores_choice():
    """The folded form's p ratio and the core's choice against the folded form at the same
    case, each judged against 1.5x; a step lost in the noise enters neither."""
    from benchmarks.measure import Results
    from benchmarks.systems import Case
    from benchmarks.targets import engine_scaling_rows

    results = Results()
    results.extra["scaling"] = {Case(2, 1, 3, 10000): (3e-7, 1), Case(2, 1, 30, 10000): (9e-7, 1),
                                Case(10, 1, 3, 10000): (1e-6, 1)}
    results.extra["scaling-folded"] = {Case(2, 1, 3, 10000): (2e-6, 1),
                                       Case(2, 1, 30, 10000): (2.2e-6, 1),
                                       Case(10, 1, 3, 10000): (-1e-9, 1)}
    rows = [(row.measurement, row.case, row.ours, row.status)
            for row in engine_scaling_rows(results)]
    assert rows == [
        ("compiled U2: cost p=30 / p=3", "n=2 m=1 p=3 D/h=10000 -> p=30", "3x", "MISSED"),
        ("compiled U2, folded form: cost p=30 / p=3", "n=2 m=1 p=3 D/h=10000 -> p=30",
         "1.1x", "met"),
        ("compiled U2: core's choice / folded form", "n=2 m=1 p=3 D/h=10000", "0.15x", "met"),
        ("compiled U2: core's choice / folded form", "n=2 m=1 p=30 D/h=10000", "0.409x",
         "met")]
