"""Error paths of the batch commands that a review found printing tracebacks or hanging:
each is now one line on stderr, rc 2, and leaves what exists as it was."""

import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from orchestrator.cli import main

ROOT = Path(__file__).resolve().parents[2]
FAST = ["--set", "simulation.T=0.2", "--executor", "serial", "--no-progress",
        "--controllers", "U1"]


def _one_line(capsys, *parts) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    for part in parts:
        assert part in err, err
    return err


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    out = tmp_path / "f"
    out.write_text("mine")
    assert main(["montecarlo", "paper", "-n", "1", *FAST, "--out", str(out)]) == 2
    _one_line(capsys, str(out), "is a file")
    assert out.read_text() == "mine"


@pytest.mark.parametrize("value", ["-1", "0", "inf", "nan"])
def test_connect_timeout_must_be_a_positive_number(tmp_path, capsys, value):
    out = tmp_path / "b"
    assert main(["montecarlo", "paper", "-n", "1", *FAST, "--connect-timeout", value,
                 "--out", str(out)]) == 2
    _one_line(capsys, "--connect-timeout", "> 0")
    assert not out.exists()


def test_a_damaged_record_database_is_named_and_left_as_it_is(tmp_path, capsys):
    out = tmp_path / "b"
    assert main(["montecarlo", "paper", "-n", "2", *FAST, "--out", str(out)]) == 0
    db = out / "records.sqlite"
    damaged = db.read_bytes()[:3000]            # a cut copy: the header survives, pages not
    db.write_bytes(damaged)
    for wal in out.glob("records.sqlite-*"):
        wal.unlink()
    capsys.readouterr()
    assert main(["summarize", str(out)]) == 2
    _one_line(capsys, "records.sqlite", "not a readable record database")
    assert main(["montecarlo", "paper", "-n", "2", *FAST, "--out", str(out)]) == 2
    _one_line(capsys, "records.sqlite", "not a readable record database")
    assert db.read_bytes() == damaged


class _Listener:
    """A TCP port that accepts connections and then stays silent or sends junk."""

    def __init__(self, junk: bytes | None):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.junk, self.conns = junk, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            if self.junk is not None:
                try:
                    conn.sendall(self.junk)
                except OSError:
                    pass

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.parametrize("junk", [None, b"HTTP/1.0 200 OK\r\n\r\n" + b"\xff" * 4096],
                         ids=["silent", "junk"])
def test_a_port_that_is_not_a_dask_scheduler_fails_in_one_line(tmp_path, junk):
    listener = _Listener(junk)
    out = tmp_path / "b"
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "orchestrator", "montecarlo", "paper", "-n", "1",
             "--set", "simulation.T=0.2", "--controllers", "U1", "--no-progress",
             "--executor", "dask", "--scheduler", f"tcp://127.0.0.1:{listener.port}",
             "--connect-timeout", "2", "--out", str(out)],
            cwd=ROOT, capture_output=True, text=True, timeout=120)
    finally:
        listener.close()
    err = proc.stderr.strip()
    assert proc.returncode == 2, err
    assert "\n" not in err and "Traceback" not in err, err
    assert f"--scheduler tcp://127.0.0.1:{listener.port}" in err
    assert not out.exists()


def test_a_resume_asking_more_storage_says_what_it_kept(tmp_path, capsys):
    out = tmp_path / "b"
    args = ["montecarlo", "paper", "-n", "2", *FAST, "--out", str(out)]
    assert main(args) == 0
    capsys.readouterr()
    assert main([*args, "--store", "full"]) == 0
    line = capsys.readouterr().out
    assert "2 already complete" in line and "2 of them stored below --store full" in line
    assert not list((out / "runs").rglob("*.parquet"))        # nothing recomputed
    assert main(args) == 0                                      # the same level: no remark
    assert "stored below" not in capsys.readouterr().out


def test_the_api_raises_the_same_errors(tmp_path):
    """The errors behind the lines above, as the Python API raises them."""
    from orchestrator.batch import montecarlo_specs, run_batch
    from orchestrator.store import RunStore
    from swdelay.errors import ConfigurationError

    specs = montecarlo_specs("paper", 1, controllers=["U1"], overrides={"simulation.T": 0.2})
    with pytest.raises(ConfigurationError, match=r"--connect-timeout: -1 is not a finite"):
        run_batch(specs, out_dir=tmp_path / "a", connect_timeout=-1)
    afile = tmp_path / "f"
    afile.write_text("mine")
    with pytest.raises(ConfigurationError, match=r"is a file; expected a batch folder"):
        run_batch(specs, out_dir=afile)
    with pytest.raises(ConfigurationError, match=r"is a file; expected a batch folder"):
        RunStore(afile)
    out = tmp_path / "b"
    run_batch(specs, out_dir=out)
    db = out / "records.sqlite"
    db.write_bytes(b"not a database" * 100)
    for wal in out.glob("records.sqlite-*"):
        wal.unlink()
    with pytest.raises(ConfigurationError, match=r"records.sqlite.*not a readable record "
                                                 r"database"):
        RunStore(out, create=False)
    assert afile.read_text() == "mine" and db.read_bytes() == b"not a database" * 100
