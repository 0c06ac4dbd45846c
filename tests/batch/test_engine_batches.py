"""The engine of a batch: refused up front when it cannot run a controller, named in the
directory's batch description, a column of ``runs.parquet``, kept apart by ``summarize``.

Oracles: the engine's own rule (:func:`orchestrator.engine.compiled_twin` on the built law)
for the up-front check; the specs' engines for the stored column; per-engine counts of
the runs for the summary.
"""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys

import pandas as pd
import pytest
from dask_cluster import worker_env
from fake_runner import FakeRunner

from orchestrator.batch import ScenarioRunner, montecarlo_specs, run_batch
from orchestrator.batch.run import describe_batch
from orchestrator.batch.runner import compiled_problem
from orchestrator.store import RunStore
from swdelay.errors import ConfigurationError

SHORT = {"simulation.T": 0.1, "signal.tau_d": 1.2}


# -- 1. a controller the compiled engine cannot run is refused before the batch ----------

def test_the_up_front_check_agrees_with_the_engine(plugin_installed):
    from orchestrator.engine import compiled_twin
    from orchestrator.scenario import Scenario

    for law in ("U1", "exact", "mylaw"):
        scenario = Scenario.load("paper", [f"controller.type={law}", "simulation.T=0.1"])
        try:
            compiled_twin(scenario.controller())
        except ConfigurationError:
            twin = False
        else:
            twin = True
        assert (compiled_problem(law) is None) == twin, law
    assert twin is False                    # mylaw, the last one, has none


def test_a_batch_the_compiled_engine_cannot_run_is_refused_and_nothing_is_written(
        plugin_installed, tmp_path):
    out = tmp_path / "mc"
    specs = montecarlo_specs("paper", 2, controllers=("mylaw", "exact"), overrides=SHORT,
                             engine="compiled")
    with pytest.raises(ConfigurationError) as info:
        run_batch(specs, out_dir=out)
    (msg,) = info.value.problems
    assert msg.startswith("2 of 4 runs are invalid, nothing was run: engine='compiled': "
                          "controller 'mylaw' (mypkg.laws.CurrentModePredictor) has no "
                          "compiled twin")
    assert "run it with the python engine (--engine python, engine='python')" in msg
    assert "engine=compiled" in msg and "\n" not in msg
    assert not out.exists()
    # the same law on the python engine is a valid batch (prepared, not run here)
    runner = ScenarioRunner()
    python = montecarlo_specs("paper", 2, controllers=("mylaw",), overrides=SHORT)
    assert [runner.prepare(s).spec.engine for s in python] == ["python", "python"]


@pytest.mark.parametrize("argv", [
    ["montecarlo", "paper", "-n", "2", "--controllers", "mylaw,U1"],
    ["sweep", "paper", "--grid", "controller.type=U1,mylaw"],
])
def test_the_cli_refuses_it_with_one_line_rc_2_and_no_directory(plugin_site, tmp_path,
                                                                 argv):
    out = tmp_path / "out"
    env = worker_env()
    env["PYTHONPATH"] = os.pathsep.join([str(plugin_site), env["PYTHONPATH"]])
    proc = subprocess.run([sys.executable, "-m", "orchestrator", *argv, "--engine",
                           "compiled", "--set", "simulation.T=0.1", "--executor", "serial",
                           "--no-progress", "--out", str(out)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert f"swdelay {argv[0]}: " in line
    assert "engine='compiled': controller 'mylaw'" in line and "no compiled twin" in line
    assert not out.exists() and proc.stdout == ""


# -- 2. the engine names the batch, is a column, and is kept apart by summarize ---------

def _fake_specs(engine, n=3):
    return montecarlo_specs("fake", n, controllers=("U1", "U2"), seed=4, engine=engine)


def test_batches_that_differ_only_by_engine_are_described_apart(tmp_path):
    runner = FakeRunner(tmp_path)
    mc = {"command": "montecarlo", "scenario": "s", "seed": 4}
    one, two = mc | {"engine": "python"}, mc | {"engine": "compiled"}
    assert describe_batch(one) != describe_batch(two)
    assert "engine compiled" in describe_batch(two)
    out = tmp_path / "b"
    run_batch(_fake_specs("python"), out_dir=out, runner=runner, batch=one)
    with pytest.raises(ConfigurationError, match=r"holds a different batch \(montecarlo, "
                       r"scenario s, engine python, .*this one is montecarlo, scenario s, "
                       r"engine compiled, seed 4.*keeping runs of different engines apart"):
        run_batch(_fake_specs("compiled"), out_dir=out, runner=runner, batch=two)
    # without a description (the Python API) the engine still tells the batches apart
    api = tmp_path / "api"
    run_batch(_fake_specs("python"), out_dir=api, runner=runner)
    with pytest.raises(ConfigurationError, match=r"holds a different batch \(run_batch, "
                       r"scenario .*engine python.*this one is run_batch, .*engine compiled"):
        run_batch(_fake_specs("compiled"), out_dir=api, runner=runner)
    assert len(RunStore(api).records()) == 6


def test_appended_engines_are_a_column_and_summarize_keeps_them_apart(tmp_path):
    from orchestrator.analysis import summarize

    runner = FakeRunner(tmp_path)
    out = tmp_path / "b"
    run_batch(_fake_specs("python"), out_dir=out, runner=runner)
    alone = summarize(out)
    assert "engine" not in alone.stats.columns            # one engine: the table as before
    assert alone.stats.set_index("variant")["runs"].to_dict() == {"U1": 3, "U2": 3}
    run_batch(_fake_specs("compiled"), out_dir=out, runner=runner, append=True)

    runs = pd.read_parquet(out / "runs.parquet")
    assert runs["engine"].value_counts().to_dict() == {"python": 6, "compiled": 6}
    assert {r["engine"] for r in RunStore(out).records().values()} == {"python", "compiled"}
    summary = summarize(out)
    stats = summary.stats.set_index(["variant", "engine"])
    assert stats["runs"].to_dict() == {("U1", "python"): 3, ("U1", "compiled"): 3,
                                       ("U2", "python"): 3, ("U2", "compiled"): 3}
    # the oracle: per-engine statistics of runs.parquet computed directly
    ok = runs[runs["status"] == "ok"]
    medians = ok.groupby(["controller", "engine"])["J"].median()
    for (variant, engine), row in stats.iterrows():
        assert row["median"] == pytest.approx(medians[(variant, engine)], rel=1e-12)
    assert "| variant | engine | runs |" in summary.markdown
    # a pair never mixes engines: U1-U2 pairs are the 3 signals of each engine
    (pairs,) = summary.pairs.loc[(summary.pairs["A"] == "U1") & (summary.pairs["B"] == "U2"),
                                 "pairs"]
    assert pairs == 6


def test_a_database_without_the_engine_column_gets_it(tmp_path):
    out = tmp_path / "old"
    with RunStore(out) as store:
        store.commit({"run_id": "a", "status": "ok", "J": 1.0, "attrs": {"engine": "compiled"},
                      "params": {"plant.D": 1.0}})
        store.commit({"run_id": "b", "status": "fmu_error", "params": {"plant.D": 1.0}})
        store.write_summary()
    db = sqlite3.connect(out / "records.sqlite")
    db.execute("ALTER TABLE runs DROP COLUMN engine")       # the layout before the column
    db.commit()
    db.close()
    with RunStore(out, create=False) as store:
        records = store.records()
        assert records["a"]["engine"] == "compiled" and records["b"]["engine"] is None
        store.commit({"run_id": "c", "status": "ok", "J": 2.0, "engine": "python",
                      "params": {"plant.D": 1.0}})
        store.write_summary(if_stale=True)
    table = pd.read_parquet(out / "runs.parquet")
    engine = table["engine"].astype(object).where(table["engine"].notna(), None)
    assert dict(zip(table["run_id"], engine)) == {"a": "compiled", "b": None, "c": "python"}


def test_rows_without_an_engine_get_the_one_batch_json_names(tmp_path):
    """A failed run of an old directory (no attrs) and a row written later by older code
    (no engine) take the engine of batch.json when every batch there names one; with two
    engines there they stay null."""
    out = tmp_path / "old"
    with RunStore(out) as store:
        store.write_manifest({"format": 1, "batches": [{"command": "montecarlo",
                                                        "engine": "compiled"}]})
        store.commit({"run_id": "a", "status": "ok", "J": 1.0, "attrs": {"engine": "compiled"}})
        store.commit({"run_id": "b", "status": "config_invalid"})
    db = sqlite3.connect(out / "records.sqlite")
    db.execute("ALTER TABLE runs DROP COLUMN engine")       # the layout before the column
    db.commit()
    db.close()
    with RunStore(out, create=False) as store:
        assert {r: v["engine"] for r, v in store.records().items()} == {"a": "compiled",
                                                                       "b": "compiled"}
    db = sqlite3.connect(out / "records.sqlite")              # older code writes a row
    db.execute("INSERT INTO runs (run_id, status) VALUES ('c', 'fmu_error')")
    db.commit()
    db.close()
    with RunStore(out, create=False) as store:
        assert store.records()["c"]["engine"] == "compiled"
        store.write_manifest({"format": 1, "batches": [{"engine": "compiled"},
                                                        {"engine": "python"}]})
    db = sqlite3.connect(out / "records.sqlite")
    db.execute("INSERT INTO runs (run_id, status) VALUES ('d', 'fmu_error')")
    db.commit()
    db.close()
    with RunStore(out, create=False) as store:
        assert store.records()["d"]["engine"] is None
