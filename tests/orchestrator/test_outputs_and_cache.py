"""Output paths (checked before work, nothing foreign replaced), the reproduction's resume
cache, its progress bars of fixed length, and simulate's progress wrapper."""

import json
import logging
import math
from concurrent.futures import ThreadPoolExecutor

import pandas as pd
import pytest

from orchestrator.outputs import MANIFEST, OutputFolder, check_output_file
from orchestrator.reproduce import execution
from orchestrator.reproduce.execution import RunCache, Runner, RunOutcome
from orchestrator.reproduce.plan import PaperRun
from orchestrator.simulate import _Progress, memory_estimate
from swdelay.errors import ConfigurationError

# ----------------------------------------------------------------------------- one file


def test_check_output_file_accepts_a_new_file_of_a_known_format(tmp_path):
    assert check_output_file(tmp_path / "r.PARQUET", (".parquet", ".csv")).name == "r.PARQUET"


@pytest.mark.parametrize(("name", "match"), [
    ("r.txt", r"extension '\.txt' does not name a format; use \.parquet or \.csv"),
    ("r", r"extension '\(none\)'"),
    ("nowhere/r.csv", r"folder '.*nowhere' does not exist"),
])
def test_check_output_file_errors(tmp_path, name, match):
    with pytest.raises(ConfigurationError, match=match):
        check_output_file(tmp_path / name, (".parquet", ".csv"))


def test_check_output_file_keeps_existing_files_unless_forced(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("mine")
    with pytest.raises(ConfigurationError, match="exists; pass --force"):
        check_output_file(path, (".csv",))
    assert check_output_file(path, (".csv",), force=True) == path
    assert path.read_text() == "mine"                 # checking never touches the file


# ----------------------------------------------------------------------------- a folder


def test_output_folder_replaces_only_its_own_unchanged_files(tmp_path):
    folder = OutputFolder(tmp_path / "out")
    folder.check(["a.csv", "b.csv"])
    (folder.folder / "a.csv").write_text("1")
    folder.written("a.csv")
    again = OutputFolder(tmp_path / "out")
    again.check(["a.csv", "b.csv"])                   # ours and unchanged: fine
    (folder.folder / "a.csv").write_text("edited by hand")
    with pytest.raises(ConfigurationError, match="'a.csv' exists and was not written"):
        OutputFolder(tmp_path / "out").check(["a.csv"])
    (folder.folder / "b.csv").write_text("a user's file")
    with pytest.raises(ConfigurationError, match=r"'a.csv' \(and 1 more\)"):
        OutputFolder(tmp_path / "out").check(["a.csv", "b.csv"])


def test_a_damaged_manifest_trusts_nothing(tmp_path):
    folder = OutputFolder(tmp_path)
    folder.check(["a.csv"])
    (tmp_path / "a.csv").write_text("1")
    folder.written("a.csv")
    (tmp_path / MANIFEST).write_text("{not json")
    with pytest.raises(ConfigurationError, match="'a.csv' exists"):
        OutputFolder(tmp_path).check(["a.csv"])


def test_output_folder_that_is_a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigurationError, match="is a file; expected a folder"):
        OutputFolder(tmp_path / "f").check([])


# ----------------------------------------------------------------------------- resume cache


def _outcome(spec, J=1.0, df=None):
    return RunOutcome(spec, "ok", J, math.nan, 0.1, True, 0.5, df, "")


def test_cache_round_trips_an_outcome_and_its_frame(tmp_path):
    cache = RunCache(tmp_path, {"scenario": 1})
    spec = PaperRun("U1", keep=True)
    df = pd.DataFrame({"time": [0.0, 1.0], "x[1]": [1.0, 0.5]})
    assert cache.get(spec) is None
    cache.put(_outcome(spec, 367.87, df))
    hit = cache.get(spec)
    assert hit.J == 367.87 and math.isnan(hit.J_other) and hit.stable
    pd.testing.assert_frame_equal(hit.df, df)
    assert cache.get(PaperRun("U1")).J == 367.87      # keep does not change the run
    assert cache.hits == 2


def test_cache_keys_name_exactly_what_was_run(tmp_path):
    a, b = RunCache(tmp_path, {"scenario": 1}), RunCache(tmp_path, {"scenario": 2})
    a.put(_outcome(PaperRun("U1")))
    assert b.get(PaperRun("U1")) is None               # another scenario: not reused
    assert a.get(PaperRun("U1", h=5e-4)) is None        # another step: not reused
    assert a.key(PaperRun("U1")) == a.key(PaperRun("U1", keep=True))


def test_a_damaged_cache_entry_is_ignored_with_a_warning(tmp_path, caplog):
    cache = RunCache(tmp_path, {})
    cache.put(_outcome(PaperRun("U2")))
    path = tmp_path / f"{cache.key(PaperRun('U2'))}.json"
    path.write_text(json.dumps({"status": "ok"}))       # truncated: fields missing
    with caplog.at_level(logging.WARNING):
        assert cache.get(PaperRun("U2")) is None
    assert str(path) in caplog.text and "running it again" in caplog.text


# ----------------------------------------------------------------------------- progress


class _Bar:
    made = []

    def __init__(self, total=None, **kw):
        self.total, self.n, self.totals = total, 0, [total]
        _Bar.made.append(self)

    def update(self, k=1):
        self.n += k
        self.totals.append(self.total)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _square(x):
    return x * x


def test_each_batch_has_a_bar_whose_total_never_changes(monkeypatch):
    import tqdm

    monkeypatch.setattr(tqdm, "tqdm", _Bar)
    _Bar.made = []
    with ThreadPoolExecutor(2) as pool:
        runner = Runner(pool, progress=True)
        assert runner.map([(_square, (i,)) for i in range(5)], "one") == [0, 1, 4, 9, 16]
        assert runner.map([(_square, (i,)) for i in range(3)], "two") == [0, 1, 4]
    assert [bar.total for bar in _Bar.made] == [5, 3]
    for bar in _Bar.made:
        assert set(bar.totals) == {bar.total} and bar.n == bar.total


def test_runner_simulates_only_what_the_cache_lacks(tmp_path, monkeypatch):
    cache = RunCache(tmp_path, {})
    cache.put(_outcome(PaperRun("U1"), 1.0))
    ran = []

    def fake_case(spec):
        ran.append(spec)
        return _outcome(spec, 2.0)

    monkeypatch.setattr(execution, "run_case", fake_case)
    with ThreadPoolExecutor(1) as pool:
        runner = Runner(pool, cache=cache)
        out = runner.run([PaperRun("U1"), PaperRun("U2"), PaperRun("U2")])
    assert [o.J for o in out] == [1.0, 2.0, 2.0]
    assert ran == [PaperRun("U2")] and runner.simulated == 1
    assert cache.get(PaperRun("U2")).J == 2.0          # stored for the next call


class _Law:
    n_states, tau = 2, 0.25

    def __call__(self, t, x, sigma):
        return t


def test_simulate_progress_counts_controller_calls_and_hides_nothing():
    bar = _Bar(total=10)
    law = _Progress(_Law(), bar, every=3)
    assert [law(t, None, 1) for t in range(10)] == list(range(10))
    assert bar.n == 9 and law.n_states == 2 and law.tau == 0.25


def test_memory_estimate_grows_with_the_horizon(paper):
    short = memory_estimate(paper)
    longer = memory_estimate(paper.with_overrides({"simulation.h": 5e-4}))
    rows = paper.simulation.n_steps + 1
    assert short == rows * (3 + 2 * 2 + 2 * 1) * 8 * 3
    assert longer == pytest.approx(2 * short, rel=1e-3)
