"""Real ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1 for the batch tests.

The processes are the same programs as the ``dask scheduler`` / ``dask worker`` console
commands (``python -m distributed.cli.dask_scheduler`` and ``...dask_worker``, run by this
interpreter), each in its own session so that teardown kills the whole process group.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def worker_env(home: Path | None = None, cache: Path | None = None) -> dict:
    """Environment of a worker that imports this checkout (optionally its own HOME/cache)."""
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
           "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    if home is not None:
        env["HOME"] = str(home)
    if cache is not None:
        env["SWDELAY_CACHE"] = str(cache)
    return env


def _stop(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)


@contextlib.contextmanager
def scheduler(tmp: Path, limit_s: float = 60.0):
    """Start a scheduler on a free port; yield ``(address, start_worker)``.

    ``start_worker(cwd, env)`` starts one single-threaded worker process there and waits
    until it is registered. Every process is killed on exit, whatever happened.
    """
    procs: list[subprocess.Popen] = []
    sched_file = tmp / "scheduler.json"
    logs = [open(tmp / "scheduler.log", "w")]  # noqa: SIM115 - closed below
    log = logs[0]
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
            env=worker_env(), stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True, cwd=tmp))
        deadline = time.monotonic() + limit_s
        while not sched_file.is_file() or not sched_file.read_text().strip():
            if time.monotonic() > deadline or procs[0].poll() is not None:
                raise RuntimeError(f"dask scheduler did not start: {tmp / 'scheduler.log'}")
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]

        def start_worker(cwd: Path, env: dict) -> subprocess.Popen:
            wlog = open(Path(cwd) / f"worker-{len(procs)}.log", "w")  # noqa: SIM115
            logs.append(wlog)
            proc = subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address,
                 "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                 "--local-directory", str(cwd)],
                env=env, cwd=cwd, stdout=wlog, stderr=subprocess.STDOUT,
                start_new_session=True)
            procs.append(proc)
            _wait_for_workers(address, len(procs) - 1, limit_s)
            return proc

        yield address, start_worker
    finally:
        for proc in reversed(procs):
            _stop(proc)
        for fh in logs:
            fh.close()


def _wait_for_workers(address: str, n: int, limit_s: float) -> None:
    from distributed import Client

    with Client(address, timeout=limit_s) as client:
        client.wait_for_workers(n, timeout=limit_s)
