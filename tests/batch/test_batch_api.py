"""The Python API of batches: what :func:`run_batch` reports, and the example of
``docs/batch.md`` (engine per spec, every keyword one run_batch takes)."""

from __future__ import annotations

import ast
import inspect
import re
import subprocess
import sys

import pandas as pd
import pytest
from dask_cluster import ROOT, worker_env
from fake_runner import FakeRunner

from orchestrator.batch import RunSpec, montecarlo_specs, run_batch, sweep_specs
from orchestrator.store import RunStore

DOC = ROOT / "docs" / "batch.md"


@pytest.mark.parametrize("store", ["summary", "decimated", "full"])
def test_the_report_names_the_storage_level_of_a_new_and_a_resumed_directory(tmp_path,
                                                                            store):
    runner = FakeRunner(tmp_path)
    out = tmp_path / "new"
    specs = [RunSpec("fake", {"fake.gain": 0.5})]
    report = run_batch(specs, out_dir=out, runner=runner, store=store)
    assert report.store == store and report.executed == 1
    (rec,) = RunStore(out).records().values()
    assert rec["store"] == store                      # the level the runs were stored at
    assert (rec["series"] is None) == (store == "summary")
    resumed = run_batch(specs, out_dir=out, runner=runner, store=store)
    assert resumed.store == store and resumed.executed == 0
    empty = run_batch([], out_dir=tmp_path / "empty", runner=runner, store=store)
    assert empty.store == store and empty.total == 0


def _api_example() -> str:
    text = DOC.read_text()
    section = text[text.index("## Python API"):]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match, "docs/batch.md lost its Python API example"
    return match.group(1)


def _calls(tree: ast.AST) -> dict[str, list[ast.Call]]:
    calls: dict[str, list[ast.Call]] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            calls.setdefault(node.func.id, []).append(node)
    return calls


def test_the_api_example_sets_the_engine_per_spec_and_calls_run_batch_as_it_is():
    calls = _calls(ast.parse(_api_example()))
    builders = calls.get("sweep_specs", []) + calls.get("montecarlo_specs", [])
    assert builders, "the example builds no specs"
    for call in builders:
        assert "engine" in {k.arg for k in call.keywords}, ast.unparse(call)
    accepted = set(inspect.signature(run_batch).parameters)
    assert "engine" not in accepted                   # the engine belongs to the spec
    for call in calls["run_batch"]:
        given = {k.arg for k in call.keywords}
        assert given <= accepted, given - accepted
    for builder in (sweep_specs, montecarlo_specs):
        assert "engine" in inspect.signature(builder).parameters


def test_the_engine_given_to_the_builders_is_every_spec_s_engine():
    sweep = sweep_specs("paper", {"plant.D": [0.9, 1.0]}, engine="compiled")
    mc = montecarlo_specs("paper", 2, controllers=("U1",), engine="compiled")
    assert {s.engine for s in sweep + mc} == {"compiled"}
    assert pd.Series([s.engine for s in sweep_specs("paper", {"plant.D": [1.0]})]).eq(
        "python").all()


def test_the_api_example_runs_as_a_script(tmp_path):
    """Saved as a file and run, the example completes: the processes executor spawns
    workers that import the script, which its __main__ guard keeps from starting again."""
    script = tmp_path / "example.py"
    script.write_text(_api_example().replace('"simulation.T": 10.0', '"simulation.T": 0.2'))
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600, env=worker_env())
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "6 runs" in proc.stdout and "decimated" in proc.stdout
    assert (tmp_path / "delay-sweep" / "summary.md").is_file()
