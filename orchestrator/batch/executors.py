"""Executors: where the tasks of a batch run (in this process, a process pool, Dask).

Each executor is opened with :func:`open_executor` *before* anything is written into the
batch directory (a Dask scheduler that cannot be reached, or has no workers, fails there
with one line) and then maps tasks to :class:`~orchestrator.batch.tasks.Outcome` objects:

- ``"serial"``: in this process (timeouts by an in-process watchdog);
- ``"processes"``: ``workers`` long-lived child processes, each with its own FMU
  instance reused with ``reset()``; the driver kills a run that exceeds its wall-clock
  timeout and retries a run whose worker died (bounded, ``retries``);
- ``"dask"``: a ``dask.distributed.LocalCluster`` with ``workers`` single-threaded worker
  processes, or an existing cluster at ``scheduler``. At most a few tasks per worker
  thread are in flight, and short runs travel in chunks (sized so that a chunk takes about
  :data:`CHUNK_SECONDS`), so the scheduler is not the bottleneck.
"""

from __future__ import annotations

import contextlib
import logging
import math
import multiprocessing
import os
import signal
import socket
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import wait as mp_wait
from typing import Any

from orchestrator.batch.tasks import (
    Outcome,
    Task,
    died_outcome,
    execute,
    execute_chunk,
    timeout_outcome,
    warm_up,
)
from swdelay.errors import ConfigurationError

log = logging.getLogger("orchestrator.batch")

#: Executors accepted by :func:`open_executor`.
EXECUTORS = ("serial", "processes", "dask")

#: Environment for worker processes: one BLAS thread, so every executor computes alike.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}

#: Seconds to reach a Dask scheduler, and to wait for its first worker.
CONNECT_TIMEOUT = 10.0

#: Target wall time of one Dask task (a chunk of runs), and the largest chunk.
CHUNK_SECONDS = 0.25
MAX_CHUNK = 256

#: Dask tasks in flight per worker thread.
IN_FLIGHT_PER_THREAD = 2


def run_serial(tasks: Sequence[Task], runner, *, timeout=None, **_
               ) -> Iterator[list[Outcome]]:
    """Yield ``[outcome]`` of each task run in this process, in order."""
    for task in tasks:
        yield [execute(task, runner, timeout)]


def _worker_main(conn, runner) -> None:
    """Loop of a ``processes`` worker: say ready, then receive lists of (task, attempt) and
    send back one outcome per task as each finishes, until told to stop (None) or the pipe
    closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
    warm_up()
    conn.send("ready")
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg is None:
            return
        for task, attempt in msg:
            conn.send(execute(task, runner, None, attempt))


def chunk_size(mean_wall: float | None) -> int:
    """Runs per message so that one takes about :data:`CHUNK_SECONDS` (1 until measured)."""
    if not mean_wall:
        return 1
    return max(1, min(MAX_CHUNK, int(CHUNK_SECONDS / max(mean_wall, 1e-6))))


@dataclass
class _Slot:
    proc: Any
    conn: Any
    pending: deque = field(default_factory=deque)   # (task, attempt) sent, not answered
    deadline: float = math.inf
    ready: bool = False
    lost: bool = False


MAX_START_UP_DEATHS = 5  # workers that die before saying "ready": a broken set-up


class ProcessPool:
    """Long-lived worker processes with outside supervision.

    Each worker gets a few runs at a time (one, until the run time is known; then as many
    as take about :data:`CHUNK_SECONDS`) and answers each as it finishes, so the driver
    always knows which run is executing. It kills a worker whose current run passes its
    deadline (``timeout``) and replaces any worker that dies: the run it was executing is
    retried up to ``retries`` more times, then recorded as ``worker_died``; the runs queued
    behind it go back to the queue without being charged.
    """

    def __init__(self, workers: int, runner, *, timeout=None, retries=2):
        self.workers, self.runner = max(1, int(workers)), runner
        self.timeout, self.retries = timeout, retries
        self.ctx = multiprocessing.get_context("spawn")
        self.slots: list[_Slot] = []
        self.start_up_deaths = 0
        self.mean_wall: float | None = None

    def _spawn(self) -> _Slot:
        parent, child = self.ctx.Pipe()
        saved = {k: os.environ.get(k) for k in WORKER_ENV}
        os.environ.update(WORKER_ENV)
        try:
            proc = self.ctx.Process(target=_worker_main, args=(child, self.runner),
                                    daemon=True, name="swdelay-worker")
            proc.start()
        finally:
            for k, v in saved.items():
                os.environ.pop(k, None) if v is None else os.environ.__setitem__(k, v)
        child.close()
        return _Slot(proc, parent)

    def close(self) -> None:
        """Stop every worker (politely, then by force)."""
        for slot in self.slots:
            with contextlib.suppress(OSError, BrokenPipeError):
                slot.conn.send(None)
        for slot in self.slots:
            slot.proc.join(timeout=2)
            if slot.proc.is_alive():
                slot.proc.kill()
                slot.proc.join()
            slot.conn.close()
        self.slots = []

    def _restart_clock(self, slot: _Slot) -> None:
        busy = slot.pending and self.timeout
        slot.deadline = time.monotonic() + self.timeout if busy else math.inf

    def _chunk(self) -> int:
        return 1 if self.timeout and not self.mean_wall else chunk_size(self.mean_wall)

    def _assign(self, slot: _Slot, queue: deque) -> None:
        size = self._chunk()
        batch = [queue.popleft()]
        while queue and len(batch) < size and batch[-1][1] == 1 and queue[0][1] == 1:
            batch.append(queue.popleft())
        slot.pending.extend(batch)
        self._restart_clock(slot)
        try:
            slot.conn.send(batch)
        except (BrokenPipeError, OSError):
            slot.lost = True  # died before it got the tasks; handled as a death

    def _replace(self, slot: _Slot, queue: deque) -> tuple:
        """Kill and respawn a slot's worker; requeue its waiting runs; return the running one."""
        if slot.proc.is_alive():
            slot.proc.kill()
        slot.proc.join()
        slot.conn.close()
        running = slot.pending.popleft() if slot.pending else (None, 0)
        queue.extendleft(reversed(slot.pending))
        fresh = self._spawn()
        slot.proc, slot.conn, slot.pending = fresh.proc, fresh.conn, deque()
        slot.ready = slot.lost = False
        slot.deadline = math.inf
        return running

    def _on_death(self, slot: _Slot, queue: deque) -> Outcome | None:
        code = slot.proc.exitcode
        task, attempt = self._replace(slot, queue)
        if task is None:
            return None
        if attempt <= self.retries:
            log.warning("worker died (exit code %s) running %s; retry %d of %d",
                        code, task.run_id[:12], attempt, self.retries)
            queue.appendleft((task, attempt + 1))
            return None
        return died_outcome(task, attempt, f"worker process died (exit code {code}) on "
                            f"each of {attempt} attempts")

    def _on_timeout(self, slot: _Slot, queue: deque) -> Outcome:
        task, attempt = self._replace(slot, queue)
        return timeout_outcome(task, attempt, self.timeout)

    def _receive(self, slot: _Slot) -> list[Outcome]:
        outs = []
        while slot.pending and slot.conn.poll():
            out = slot.conn.recv()
            slot.pending.popleft()
            wall = out.record.get("wall_s") or 0.0
            self.mean_wall = wall if self.mean_wall is None else \
                0.9 * self.mean_wall + 0.1 * wall
            outs.append(out)
        self._restart_clock(slot)
        return outs

    def _poll(self, slot: _Slot, ready: set, queue: deque) -> list[Outcome]:
        if slot.lost:
            return [o for o in [self._on_death(slot, queue)] if o]
        outs = []
        if slot.conn in ready:
            try:
                outs = self._receive(slot)
            except (EOFError, OSError):
                slot.proc.join(timeout=5)
                return outs + [o for o in [self._on_death(slot, queue)] if o]
            if outs:
                return outs
        if slot.proc.sentinel in ready or not slot.proc.is_alive():
            slot.proc.join(timeout=5)
            with contextlib.suppress(EOFError, OSError):
                outs = self._receive(slot)          # answers sent just before it died
            return outs + [o for o in [self._on_death(slot, queue)] if o]
        if time.monotonic() > slot.deadline:
            return [self._on_timeout(slot, queue)]
        return []

    def _start_up(self, slot: _Slot, ready: set, queue: deque) -> None:
        """Mark a new worker ready (its imports are done) or replace it if it died."""
        if slot.conn in ready:
            try:
                slot.ready = slot.conn.recv() == "ready"
            except (EOFError, OSError):
                slot.ready = False
        if not slot.ready and (slot.proc.sentinel in ready or not slot.proc.is_alive()):
            slot.proc.join(timeout=5)
            code = slot.proc.exitcode
            self.start_up_deaths += 1
            if self.start_up_deaths > MAX_START_UP_DEATHS:
                raise RuntimeError(
                    f"batch workers die while starting ({self.start_up_deaths} times, last "
                    f"exit code {code}) before running any task: a script that calls "
                    "run_batch needs an `if __name__ == \"__main__\":` guard (workers are "
                    "spawned), and the runner must be importable and picklable; finished "
                    "runs are kept, rerun the same batch to resume")
            self._replace(slot, queue)

    def run(self, tasks: Sequence[Task]) -> Iterator[list[Outcome]]:
        """Yield the outcomes of the tasks in completion order, a list of those that arrived
        together at a time (one outcome per task in all).

        After a complete run the workers stay up for the next call (:meth:`close` stops
        them); after an exception, or an iteration abandoned early, they are stopped.
        """
        queue = deque((t, 1) for t in tasks)
        wanted = min(self.workers, len(queue))
        self.slots += [self._spawn() for _ in range(wanted - len(self.slots))]
        complete = False
        try:
            while queue or any(s.pending for s in self.slots):
                yield from self._round(queue)
            complete = True
        finally:
            if not complete:
                self.close()

    def _round(self, queue: deque) -> Iterator[list[Outcome]]:
        for slot in self.slots:
            if slot.ready and not slot.pending and queue:
                # only an idle worker gets work: one that is sending outcomes while the
                # driver sends it tasks could fill both pipes and deadlock
                self._assign(slot, queue)
        busy = [s for s in self.slots if s.pending]
        starting = [s for s in self.slots if not s.ready]
        watched = busy + starting
        wait_s = min([s.deadline for s in busy] + [time.monotonic() + 1.0])
        ready = set(mp_wait([s.conn for s in watched] + [s.proc.sentinel for s in watched],
                            timeout=max(0.0, wait_s - time.monotonic())))
        for slot in starting:
            self._start_up(slot, ready, queue)
        outs = [out for slot in busy for out in self._poll(slot, ready, queue)]
        if outs:
            yield outs


def run_processes(tasks, runner, *, workers=None, timeout=None, retries=2, **_):
    """Yield lists of outcomes from a :class:`ProcessPool` of ``workers`` (default: CPU
    count)."""
    pool = ProcessPool(workers or os.cpu_count() or 1, runner, timeout=timeout,
                       retries=retries)
    try:
        yield from pool.run(tasks)
    finally:
        pool.close()


@contextlib.contextmanager
def _quiet_distributed():
    """Keep distributed's INFO chatter out of the batch output unless DEBUG logging is on.

    Worker deaths and retries are reported by this module's own warnings and records.
    """
    logger = logging.getLogger("distributed")
    saved = logger.level
    if not logging.getLogger().isEnabledFor(logging.DEBUG):
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(saved)


def check_scheduler_address(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Fail fast, with one line, when ``address`` is malformed or nothing listens there.

    Raises
    ------
    ConfigurationError
        Naming the address and what is wrong.
    """
    from distributed.comm import get_address_host_port
    from distributed.comm.addressing import parse_address

    try:
        scheme, _ = parse_address(address, strict=True)
        host, port = get_address_host_port(address)
    except (ValueError, TypeError) as exc:
        raise ConfigurationError(f"--scheduler {address!r}: malformed address ({exc}); "
                                 "expected e.g. tcp://head:8786") from None
    if scheme not in ("tcp", "tls"):
        return
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ConfigurationError(f"--scheduler {address}: cannot connect within "
                                 f"{timeout:g} s ({why})") from None


def _client_within(Client, scheduler: str, connect_timeout: float):
    """``Client(scheduler)``, or ConfigurationError if no Dask scheduler answers there.

    The TCP connect is checked before (:func:`check_scheduler_address`), but a listener
    that accepts and never speaks Dask would hold ``Client()`` in its handshake for ever,
    and one that sends other bytes makes it fail in odd ways (a 3 EiB allocation): the
    client is therefore made in a helper thread that gets ``connect_timeout`` plus a grace
    of 5 s, and any failure is one line. A thread left hanging is a daemon: it holds no
    lock of ours and ends with the process.
    """
    import threading

    box: dict = {}

    def connect():
        try:
            box["client"] = Client(scheduler, timeout=connect_timeout)
        except BaseException as exc:  # noqa: BLE001 - reported below as one line
            box["error"] = exc

    thread = threading.Thread(target=connect, name="swdelay-dask-connect", daemon=True)
    thread.start()
    thread.join(connect_timeout + 5.0)
    if thread.is_alive():
        raise ConfigurationError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                                 f"{connect_timeout:g} s (is this the scheduler's port, "
                                 "usually 8786, and not e.g. its dashboard's?)")
    if "error" in box:
        exc = box["error"]
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise ConfigurationError(f"--scheduler {scheduler}: not usable as a Dask scheduler "
                                 f"({type(exc).__name__}{': ' + text if text else ''})")
    return box["client"]


def dask_setup(worker) -> None:
    """The preload of our LocalCluster's worker processes: they ignore SIGINT, as the
    ``processes`` workers do, because Ctrl-C is the driver's to handle.

    A terminal sends Ctrl-C to the whole process group, workers included; asyncio's
    handler in a worker stops it at the first and raises at the second, so that a second
    Ctrl-C during the driver's cleanup printed a KeyboardInterrupt traceback per worker.
    Workers of an external cluster (``--scheduler``) keep their own handling.
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def dask_client(workers=None, scheduler=None, connect_timeout: float = CONNECT_TIMEOUT):
    """A ``distributed.Client``: to ``scheduler``, or to a new single-threaded LocalCluster.

    An external scheduler must be reachable within ``connect_timeout`` seconds and have
    a worker within the same time, else ConfigurationError. The LocalCluster is created
    with ``allowed-failures = 0`` so that every worker death comes back to the driver as
    ``KilledWorker`` and is counted against ``retries``, and with ``worker-saturation =
    1.0`` so that a worker holds only the task it runs. An existing scheduler keeps its
    own settings (each of our retries then allows its ``allowed-failures`` deaths more).
    """
    import dask
    from distributed import Client, LocalCluster

    with _quiet_distributed():
        if scheduler:
            check_scheduler_address(scheduler, connect_timeout)
            client = _client_within(Client, scheduler, connect_timeout)
            with client:
                try:
                    client.wait_for_workers(1, timeout=connect_timeout)
                except (TimeoutError, OSError):
                    raise ConfigurationError(
                        f"--scheduler {scheduler}: no worker joined within "
                        f"{connect_timeout:g} s (start some with `dask worker "
                        f"{scheduler} --nthreads 1`)") from None
                yield client
            return
        with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                              "distributed.scheduler.worker-saturation": 1.0,
                              "distributed.nanny.pre-spawn-environ": WORKER_ENV}):
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.CRITICAL,
                                   preload=[__name__])     # dask_setup below
        with cluster, Client(cluster) as client:
            yield client


class DaskRunner:
    """Bounded, chunked submission of tasks to a Dask client, with bounded retries.

    Fresh tasks go out in chunks of up to :data:`MAX_CHUNK` runs, sized from the mean run
    time seen so far; at most :data:`IN_FLIGHT_PER_THREAD` chunks per worker thread are in
    flight. When a chunk of several runs fails (a worker died), its runs are resubmitted
    one by one without counting an attempt (it is not known which run killed the worker);
    a single run that fails counts one attempt and, after ``retries`` more, is recorded as
    ``worker_died``.
    """

    def __init__(self, client, runner, *, timeout=None, retries=2):
        self.client, self.runner = client, runner
        self.timeout, self.retries = timeout, retries
        self.mean_wall = None
        self.count = 0

    def _threads(self) -> int:
        return max(1, sum(self.client.nthreads().values()))


    def run(self, tasks: Sequence[Task]) -> Iterator[list[Outcome]]:
        """Yield the outcomes of the tasks in completion order, those of the chunks that
        finished together as one list (one outcome per task in all)."""
        from distributed import wait

        fresh, retry = deque(tasks), deque()
        jobs: dict[str, tuple[list[Task], int]] = {}
        futures: dict[str, Any] = {}
        limit, checked = IN_FLIGHT_PER_THREAD * self._threads(), time.monotonic()

        def submit():
            if retry:
                chunk, attempt = [retry[0][0]], retry.popleft()[1]
            else:
                size = chunk_size(self.mean_wall)
                chunk, attempt = [fresh.popleft() for _ in range(min(size, len(fresh)))], 1
            self.count += 1
            key = f"swdelay-{chunk[0].run_id[:16]}-{attempt}-{self.count}"
            fut = self.client.submit(execute_chunk, chunk, self.runner, self.timeout,
                                     attempt, pure=False, key=key)
            jobs[fut.key] = (chunk, attempt)
            futures[fut.key] = fut

        while fresh or retry or jobs:
            while (fresh or retry) and len(jobs) < limit:
                submit()
            # distributed.wait returns as soon as one is done (as_completed's iterator
            # polls every 100 ms, which capped short runs at a few hundred per second)
            done, _ = wait(list(futures.values()), return_when="FIRST_COMPLETED")
            outs = []
            for fut in done:
                chunk, attempt = jobs.pop(fut.key)
                del futures[fut.key]
                outs.extend(self._collect(fut, chunk, attempt, retry))
            if outs:
                yield outs
            if time.monotonic() - checked > 2.0:
                limit, checked = IN_FLIGHT_PER_THREAD * self._threads(), time.monotonic()

    def _collect(self, fut, chunk, attempt, retry) -> Iterator[Outcome]:
        try:
            outcomes = fut.result()
        except Exception as exc:  # noqa: BLE001 - KilledWorker, lost connections
            yield from self._failed(chunk, attempt, exc, retry)
            return
        finally:
            fut.release()
        for out in outcomes:
            wall = out.record.get("wall_s") or 0.0
            self.mean_wall = wall if self.mean_wall is None else \
                0.8 * self.mean_wall + 0.2 * wall
        yield from outcomes

    def _failed(self, chunk, attempt, exc, retry) -> Iterator[Outcome]:
        if len(chunk) > 1:
            log.warning("dask chunk of %d runs failed (%s); running them one by one",
                        len(chunk), type(exc).__name__)
            retry.extend((t, attempt) for t in chunk)
            return
        (task,) = chunk
        if attempt <= self.retries:
            log.warning("dask task %s failed (%s); retry %d of %d", task.run_id[:12],
                        type(exc).__name__, attempt, self.retries)
            retry.append((task, attempt + 1))
            return
        yield died_outcome(task, attempt, f"{type(exc).__name__}: {exc}")


@contextlib.contextmanager
def open_executor(executor: str, runner, *, workers=None, scheduler=None, timeout=None,
                  retries=2, connect_timeout: float = CONNECT_TIMEOUT):
    """Start an executor; yield ``run(tasks)``; stop it on exit.

    ``run(tasks)`` yields lists of :class:`~orchestrator.batch.tasks.Outcome`: those that
    arrived together (one chunk or one round of the pool), to be committed together.

    Raises
    ------
    ConfigurationError
        For an unknown executor, or a Dask scheduler that cannot be used.
    """
    if executor not in EXECUTORS:
        raise ConfigurationError(f"executor: {executor!r} is not one of {EXECUTORS}")
    if executor == "serial":
        yield lambda tasks: run_serial(tasks, runner, timeout=timeout)
    elif executor == "processes":
        pool = ProcessPool(workers or os.cpu_count() or 1, runner, timeout=timeout,
                           retries=retries)
        try:
            yield pool.run
        finally:
            pool.close()
    else:
        with dask_client(workers, scheduler, connect_timeout) as client:
            yield DaskRunner(client, runner, timeout=timeout, retries=retries).run
