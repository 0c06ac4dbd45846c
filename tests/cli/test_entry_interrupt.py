"""Ctrl-C at any moment of ``python -m orchestrator`` ends with one line and status 130.

The command line takes about a second to import (NumPy, pandas, every command); a SIGINT
then used to print a traceback. The signal is sent at increasing delays, from the moment
the interpreter has started (Python's own start-up, ``site`` and ``import orchestrator``,
is not ours to handle) to well into the run of a long simulation.
"""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support.fakes import LONG_SCENARIO

ROOT = Path(__file__).resolve().parents[2]


def _interpreter_start_up() -> float:
    """Seconds until ``import orchestrator`` is done in a fresh interpreter (the slowest
    of two), so that the signal is not sent while Python itself is still starting."""
    took = []
    for _ in range(2):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import orchestrator"], cwd=ROOT, check=True)
        took.append(time.perf_counter() - start)
    return max(took)


@pytest.mark.slow
def test_ctrl_c_while_the_cli_imports_or_runs_is_one_line_and_130(tmp_path):
    scenario = tmp_path / "long.toml"
    scenario.write_text(LONG_SCENARIO.format(T="2000"))
    first = max(0.05, 2.0 * _interpreter_start_up())
    for delay in (first, first + 0.05, first + 0.1, first + 0.2, first + 0.4, first + 0.8,
                  first + 1.6):
        proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "simulate",
                                 str(scenario), "--quiet"], cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f"SIGINT after {delay:.2f} s was lost; stderr: {err[-2000:]}")
        assert proc.returncode == 130, (delay, err)
        assert "Traceback" not in err, (delay, err)
        assert err.strip() in ("swdelay: interrupted", "swdelay simulate: interrupted"), \
            (delay, err)
        assert "J = " not in out
