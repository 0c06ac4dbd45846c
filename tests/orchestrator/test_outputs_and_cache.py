"""Output paths (checked before work, nothing foreign replaced) and simulate's progress
wrapper. The reproduction's resume cache and progress bars: test_reproduce_execution.py."""

import pytest
from support.fakes import RecordingBar

from orchestrator.outputs import MANIFEST, OutputFolder, check_output_file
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


# ----------------------------------------------------------------------------- simulate's progress


class _Law:
    n_states, tau = 2, 0.25

    def __call__(self, t, x, sigma):
        return t


def test_simulate_progress_counts_controller_calls_and_hides_nothing():
    bar = RecordingBar(total=10)
    law = _Progress(_Law(), bar, every=3)
    assert [law(t, None, 1) for t in range(10)] == list(range(10))
    assert bar.n == 9 and law.n_states == 2 and law.tau == 0.25


def test_memory_estimate_grows_with_the_horizon(paper):
    short = memory_estimate(paper)
    longer = memory_estimate(paper.with_overrides({"simulation.h": 5e-4}))
    rows = paper.simulation.n_steps + 1
    assert short == rows * (3 + 2 * 2 + 2 * 1) * 8 * 3
    assert longer == pytest.approx(2 * short, rel=1e-3)
