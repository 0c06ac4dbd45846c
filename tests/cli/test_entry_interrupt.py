"""Ctrl-C at any moment of ``python -m orchestrator`` ends with one line and status 130.

The command line takes about a second to import (NumPy, pandas, every command); a SIGINT
then used to print a traceback. The signal is sent at increasing delays, from the moment
the interpreter has started (Python's own start-up, ``site`` and ``import orchestrator``,
is not ours to handle) to well into the run of a long simulation.
"""

import os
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
    first = max(0.1, 3.0 * _interpreter_start_up())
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


# Where Python would lose a KeyboardInterrupt raised by the SIGINT handler: inside an
# import (a C extension reports "ImportError: initialization failed", importlib's
# module-lock callback drops it: both seen when Ctrl-C met a lazy import of SciPy) and
# inside a finaliser. Each child below sends itself SIGINT at exactly such a point, then
# waits 10 s in its command; the interrupt must end that wait with one line and 130.
CHILD = """
import os, signal, sys, time
sys.path[:0] = [{here!r}, {root!r}]
from orchestrator.__main__ import run_interruptible

def wait_to_be_interrupted():
    for _ in range(1000):
        time.sleep(0.01)
    print("not interrupted", flush=True)

{body}

sys.exit(run_interruptible(command, None))
"""

MODULE_THAT_IS_INTERRUPTED = """
import os, pathlib, signal
os.kill(os.getpid(), signal.SIGINT)
total = 0
for i in range(200_000):
    total += i
pathlib.Path(__file__).with_suffix(".done").write_text(str(total))
"""

IN_AN_IMPORT = """
def command(argv):
    import interrupted_module
    wait_to_be_interrupted()
    return 0
"""

IN_A_FINALISER = """
class Interrupted:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        total = 0
        for i in range(200_000):
            total += i
        print("finalised", flush=True)

def command(argv):
    Interrupted()
    wait_to_be_interrupted()
    return 0
"""

A_FINALISER_THAT_FAILS = """
class Failing:
    def __del__(self):
        raise ValueError("a finaliser's own error")

def command(argv):
    Failing()
    print("went on", flush=True)
    return 0
"""


def _script(tmp_path, template, body):
    """The child's script: ``template`` around ``body``, importing from tmp_path and ROOT."""
    script = tmp_path / "child.py"
    script.write_text(template.format(here=str(tmp_path), root=str(ROOT), body=body))
    return [sys.executable, str(script)]


def _child(tmp_path, body, preexec_fn=None):
    (tmp_path / "interrupted_module.py").write_text(MODULE_THAT_IS_INTERRUPTED)
    return subprocess.run(_script(tmp_path, CHILD, body), cwd=ROOT, capture_output=True,
                          text=True, timeout=60, preexec_fn=preexec_fn)


def test_ctrl_c_inside_an_import_waits_for_the_import_then_interrupts(tmp_path):
    done = _child(tmp_path, IN_AN_IMPORT)
    assert (done.returncode, done.stdout, done.stderr) == (130, "", "swdelay: interrupted\n")
    # the module ran to its end: the interrupt came after the import
    assert (tmp_path / "interrupted_module.done").read_text() == str(sum(range(200_000)))


def test_ctrl_c_swallowed_by_a_finaliser_is_delivered_again(tmp_path):
    done = _child(tmp_path, IN_A_FINALISER)
    # the finaliser is cut short, as Python does; what changes is that the interrupt it
    # swallowed (printed as "Exception ignored in ...") now ends the command
    assert (done.returncode, done.stdout, done.stderr) == (130, "", "swdelay: interrupted\n")


def test_another_error_in_a_finaliser_is_still_reported_as_python_does(tmp_path):
    done = _child(tmp_path, A_FINALISER_THAT_FAILS)
    assert (done.returncode, done.stdout) == (0, "went on\n")
    assert "Exception ignored in" in done.stderr
    assert "ValueError: a finaliser's own error" in done.stderr


def test_the_handlers_are_put_back_after_the_command():
    from orchestrator.__main__ import run_interruptible

    before = (signal.getsignal(signal.SIGINT), sys.unraisablehook)
    seen = []

    def command(argv):
        seen.append((argv, signal.getsignal(signal.SIGINT) is not before[0],
                     sys.unraisablehook is not before[1]))
        return 7

    assert run_interruptible(command, ["x"]) == 7
    assert seen == [(["x"], True, True)]
    assert (signal.getsignal(signal.SIGINT), sys.unraisablehook) == before

    def after(signum, frame):
        """The handler wanted once the command has returned."""

    try:
        assert run_interruptible(command, None, sigint_after=after) == 7
        assert signal.getsignal(signal.SIGINT) is after
    finally:
        signal.signal(signal.SIGINT, before[0])


LAST_ACT_AN_IMPORT = """
def command(argv):
    import interrupted_module
    return 0
"""

INTERRUPTED_AGAIN_BEFORE_THE_RETRY = """
def command(argv):
    try:
        import quick_module          # its interrupt waits, to be delivered in 10 ms
        os.kill(os.getpid(), signal.SIGINT)
        total = 0
        for i in range(10):
            total += i
        return 0
    except KeyboardInterrupt:        # a cleanup longer than the retry: not cut short
        time.sleep(0.1)
        print("cleaned up", flush=True)
        return 130
"""

QUICK_MODULE = """
import os, signal
os.kill(os.getpid(), signal.SIGINT)
"""

HANGING_IMPORT = """
import orchestrator.__main__
orchestrator.__main__.MAX_DEFER_S = 0.3

def command(argv):
    import hanging_module
    return 0
"""

HANGING_MODULE = """
import os, signal, time
os.kill(os.getpid(), signal.SIGINT)
while True:
    time.sleep(0.01)
"""


def test_an_interrupt_waiting_when_the_command_returns_makes_it_130(tmp_path):
    done = _child(tmp_path, LAST_ACT_AN_IMPORT)
    assert (done.returncode, done.stdout, done.stderr) == (130, "", "swdelay: interrupted\n")


def test_one_interrupt_is_delivered_once_not_again_inside_the_cleanup(tmp_path):
    (tmp_path / "quick_module.py").write_text(QUICK_MODULE)
    done = _child(tmp_path, INTERRUPTED_AGAIN_BEFORE_THE_RETRY)
    assert (done.returncode, done.stdout, done.stderr) == (130, "cleaned up\n", "")


def test_an_import_that_hangs_is_interrupted_after_a_bounded_wait(tmp_path):
    (tmp_path / "hanging_module.py").write_text(HANGING_MODULE)
    done = _child(tmp_path, HANGING_IMPORT)
    assert (done.returncode, done.stderr) == (130, "swdelay: interrupted\n")


def test_with_stderr_closed_the_interrupt_is_130_and_stdout_stays_clean(tmp_path):
    done = _child(tmp_path, IN_AN_IMPORT, preexec_fn=lambda: os.close(2))
    assert (done.returncode, done.stdout) == (130, "")


@pytest.mark.slow
def test_a_cli_started_with_sigint_ignored_keeps_ignoring_it(tmp_path):
    scenario = tmp_path / "long.toml"
    scenario.write_text(LONG_SCENARIO.format(T="2000"))
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator", "simulate", str(scenario),
                             "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        for delay in (0.3, 1.0, 1.0):           # while loading, then while running
            time.sleep(delay)
            proc.send_signal(signal.SIGINT)
        time.sleep(1.0)
        assert proc.poll() is None, proc.communicate()
    finally:
        proc.kill()
        proc.communicate()


# The same through main(), the process's entry, with a stand-in for the command line.
MAIN_CHILD = """
import fcntl, os, signal, sys, threading, time, types
HERE = {here!r}
sys.path[:0] = [HERE, {root!r}]
import orchestrator.__main__ as entry

{body}

cli = types.ModuleType("orchestrator.cli")
cli.main = command
sys.modules["orchestrator.cli"] = cli
status = entry.main([])
exec("")
sys.exit(status)
"""

FILL_STDERR_THEN_INTERRUPT = """
flags = fcntl.fcntl(2, fcntl.F_GETFL)       # stderr's pipe full: the line will block
fcntl.fcntl(2, fcntl.F_SETFL, flags | os.O_NONBLOCK)
try:
    while True:
        os.write(2, b"x" * 4096)
except BlockingIOError:
    pass
fcntl.fcntl(2, fcntl.F_SETFL, flags)

def command(argv):
    print("ready", flush=True)
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(10**6):
        pass
    return 0
"""

A_THREAD_JOINED_AT_EXIT = """
def command(argv):
    threading.Thread(target=time.sleep, args=(10,)).start()
    print("done", flush=True)
    return 0
"""

WRITES_A_FILE_THEN_INTERRUPTED = """
def command(argv):
    out = open(os.path.join(HERE, "results.csv"), "w")
    out.write("run,J\\n1,0.5\\n")
    out.flush()
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(10**6):
        pass
    return 0
"""


def _main_child(tmp_path, body, **popen):
    return subprocess.Popen(_script(tmp_path, MAIN_CHILD, body), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **popen)


def test_a_second_ctrl_c_while_the_line_is_written_is_still_one_line_and_130(tmp_path):
    proc = _main_child(tmp_path, FILL_STDERR_THEN_INTERRUPT)
    assert proc.stdout.readline() == b"ready\n"
    time.sleep(0.5)                     # the first interrupt's line waits on the full pipe
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert (proc.returncode, err.lstrip(b"x")) == (130, b"swdelay: interrupted\n")


def test_ctrl_c_while_python_joins_threads_at_exit_is_130_without_a_traceback(tmp_path):
    proc = _main_child(tmp_path, A_THREAD_JOINED_AT_EXIT)
    assert proc.stdout.readline() == b"done\n"
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert (proc.returncode, err) == (130, b"swdelay: interrupted\n")


def test_with_stderr_closed_no_message_goes_into_a_file_the_command_opened(tmp_path):
    proc = _main_child(tmp_path, WRITES_A_FILE_THEN_INTERRUPTED,
                       preexec_fn=lambda: os.close(2))
    out, _ = proc.communicate(timeout=60)
    assert (proc.returncode, out) == (130, b"")
    assert (tmp_path / "results.csv").read_text() == "run,J\n1,0.5\n"


def test_an_interrupt_waits_only_inside_an_import_not_in_importlib_helpers(tmp_path):
    import importlib.util

    from orchestrator.__main__ import _importing

    seen = {}

    class Finder:                  # called by find_spec: on a search, not in an import
        @staticmethod
        def find_spec(name, path=None, target=None):
            if name == "swdelay_no_such_module":
                seen["find_spec"] = _importing(sys._getframe())
            return None

    (tmp_path / "swdelay_probe_module.py").write_text(
        "import sys\nfrom orchestrator.__main__ import _importing\n"
        "SEEN = _importing(sys._getframe())\n")
    sys.meta_path.insert(0, Finder)
    sys.path.insert(0, str(tmp_path))
    try:
        assert importlib.util.find_spec("swdelay_no_such_module") is None
        import swdelay_probe_module
    finally:
        sys.meta_path.remove(Finder)
        sys.path.remove(str(tmp_path))
        sys.modules.pop("swdelay_probe_module", None)
    assert seen == {"find_spec": False}
    assert swdelay_probe_module.SEEN is True
    assert _importing(sys._getframe()) is False


@pytest.mark.parametrize("error", [RuntimeError("reentrant call inside <stderr>"),
                                   BrokenPipeError(), ValueError("I/O on closed file")])
def test_the_last_line_goes_out_whatever_flushing_the_streams_raises(error, capfd):
    """The handler that exits flushes stdout and stderr first; a flush that fails (a
    write the signal interrupted raises RuntimeError) must not stop the line or the exit."""
    from orchestrator.__main__ import _flush, _say_interrupted

    class Failing:
        def flush(self):
            raise error

    _flush(Failing())
    _flush(None)
    saved = sys.stderr
    sys.stderr = Failing()
    try:
        _say_interrupted()
    finally:
        sys.stderr = saved
    assert capfd.readouterr().err == "swdelay: interrupted\n"


@pytest.mark.parametrize("argv", [["simulate", "paper", "--set", "simulation.T=0.5"],
                                  ["scenario", "list"]])
def test_output_into_a_pipe_whose_reader_is_gone_ends_quietly_with_141(argv):
    """``swdelay ... | head -1``: the reader closes the pipe before the command writes.
    The command ends with 128 + SIGPIPE and nothing on stderr (it printed a
    BrokenPipeError traceback)."""
    read, write = os.pipe()
    os.close(read)                       # the reader is gone before the first write
    proc = subprocess.run([sys.executable, "-m", "orchestrator", *argv], cwd=ROOT,
                          stdout=write, stderr=subprocess.PIPE, text=True, timeout=120)
    os.close(write)
    assert proc.returncode == 141, proc.stderr
    assert proc.stderr == ""


def test_simulate_writes_its_files_even_when_the_reader_of_stdout_is_gone(tmp_path):
    out, plot = tmp_path / "run.parquet", tmp_path / "run.png"
    read, write = os.pipe()
    os.close(read)
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "simulate", "paper", "--set",
                           "simulation.T=0.5", "--out", str(out), "--plot", str(plot)],
                          cwd=ROOT, stdout=write, stderr=subprocess.PIPE, text=True,
                          timeout=120)
    os.close(write)
    assert proc.returncode == 141 and proc.stderr == ""
    assert out.stat().st_size > 0 and plot.stat().st_size > 0
