"""The engine in batches: part of the run id, carried to the worker, same J as Python.

Oracles: the canonical-JSON run id (:func:`run_id_of` of the payload) for the fast path;
the Python-loop batch of the same specs for the compiled batch's J (1e-12 relative).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.batch import RunSpec, montecarlo_specs, run_batch, run_id_of, sweep_specs
from orchestrator.store import RunStore
from swdelay.errors import ConfigurationError

ROOT = Path(__file__).resolve().parents[2]
DIGESTS = {"scenario_sha256": "s" * 64, "fmu": "f" * 64, "code": {"version": "0", "sha256": "c"}}


def test_engine_is_part_of_the_run_id_and_the_pair_key():
    py = RunSpec("paper", {"plant.D": 1.0}, seed=3, sample=1)
    cc = RunSpec("paper", {"plant.D": 1.0}, seed=3, sample=1, engine="compiled")
    assert "engine" not in py.payload(**DIGESTS)          # Python-loop ids are unchanged
    assert cc.payload(**DIGESTS)["engine"] == "compiled"
    assert cc.run_id(**DIGESTS) == run_id_of(cc.payload(**DIGESTS))
    assert cc.run_id(**DIGESTS) != py.run_id(**DIGESTS)
    assert cc.pair_key("s") != py.pair_key("s")
    u2 = cc.with_overrides(**{"controller.type": "U2"})
    assert u2.engine == "compiled" and u2.pair_key("s") == cc.pair_key("s")
    assert "engine=compiled" in cc.describe()


def test_spec_builders_carry_the_engine():
    assert {s.engine for s in montecarlo_specs("paper", 2, engine="compiled")} == {"compiled"}
    assert {s.engine for s in sweep_specs("paper", {"plant.D": [0.9, 1.0]},
                                          engine="compiled")} == {"compiled"}


def test_unknown_engine_is_refused():
    with pytest.raises(ConfigurationError, match="engine: 'gpu' is not one of python, "
                                                 "compiled"):
        RunSpec("paper", engine="gpu")


def _js(out):
    with RunStore(out, create=False) as store:
        records = store.records()
    return {(r["sample"], r["controller"]): r for r in records.values()}


def test_compiled_montecarlo_equals_python_montecarlo(tmp_path):
    over = {"simulation.T": 2.0}
    got = {}
    for engine in ("python", "compiled"):
        specs = montecarlo_specs("paper", 2, controllers=("U1", "U2", "exact"), seed=5,
                                 overrides=over, engine=engine)
        report = run_batch(specs, executor="serial", out_dir=tmp_path / engine)
        assert report.line()
        got[engine] = _js(tmp_path / engine)
    assert got["python"].keys() == got["compiled"].keys() and len(got["python"]) == 6
    for key, ref in got["python"].items():
        rec = got["compiled"][key]
        assert ref["status"] == rec["status"] == "ok"
        assert rec["attrs"]["engine"] == "compiled" and ref["attrs"]["engine"] == "python"
        assert rec["run_id"] != ref["run_id"]
        assert abs(rec["J"] - ref["J"]) <= 1e-12 * abs(ref["J"]), key


def test_cli_montecarlo_and_sweep_engine_option(tmp_path):
    base = [sys.executable, "-m", "orchestrator"]
    mc = subprocess.run(base + ["montecarlo", "paper", "-n", "1", "--controllers", "U1",
                                "--set", "simulation.T=1", "--executor", "serial",
                                "--no-progress", "--engine", "compiled",
                                "--out", str(tmp_path / "mc")],
                        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert mc.returncode == 0, mc.stderr
    assert [r["attrs"]["engine"] for r in _js(tmp_path / "mc").values()] == ["compiled"]
    sw = subprocess.run(base + ["sweep", "paper", "--grid", "plant.D=0.9,1.0",
                                "--set", "simulation.T=1", "--executor", "serial",
                                "--no-progress", "--engine", "compiled",
                                "--out", str(tmp_path / "sw")],
                        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert sw.returncode == 0, sw.stderr
    with RunStore(tmp_path / "sw", create=False) as store:
        assert {r["attrs"]["engine"] for r in store.records().values()} == {"compiled"}
    bad = subprocess.run(base + ["montecarlo", "paper", "-n", "1", "--engine", "warp",
                                 "--out", str(tmp_path / "bad")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "invalid choice: 'warp'" in bad.stderr
