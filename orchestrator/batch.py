"""Batch co-simulation: run specs, content-addressed run ids, executors, durable results.

A :class:`RunSpec` is a scenario (a shipped name or a TOML path), a set of overrides
(``key -> value``, the ``--set`` keys of the scenario) and, for a Monte Carlo sample, a
root ``seed`` and a ``sample`` index. Its :func:`run_id` is the sha256 of a canonical JSON
serialisation (sorted keys, exact float repr) of the spec, the scenario file's sha256 and
the FMU's sha256, so the same run always has the same id and file.

:func:`run_batch` runs the specs without a complete record in ``out_dir`` on one of three
executors and commits each result atomically through :class:`orchestrator.store.RunStore`:

- ``"serial"``: in this process (timeouts by an in-process watchdog);
- ``"processes"``: ``workers`` long-lived child processes, each with its own FMU
  instance reused with ``reset()``; the driver kills a run that exceeds its wall-clock
  timeout and retries a run whose worker died (bounded, ``retries``);
- ``"dask"``: a ``dask.distributed.LocalCluster`` with ``workers`` single-threaded worker
  processes, or an existing cluster at ``scheduler``.

Model errors (``config_invalid``, ``fmu_error``, ``diverged``, ``timeout``) are recorded
once and never retried; only ``worker_died`` is retried.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import importlib.metadata
import itertools
import json
import logging
import math
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from multiprocessing.connection import wait as mp_wait
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.cosim import sha256_file
from orchestrator.results import decay_ratio, is_stable
from orchestrator.store import STATUSES, RunStore
from swdelay.errors import ConfigurationError, FMUError

log = logging.getLogger(__name__)

#: Version of the canonical serialisation; bump it when the payload layout changes.
SPEC_FORMAT = 1

#: Executors accepted by :func:`run_batch`.
EXECUTORS = ("serial", "processes", "dask")

#: Override keys that select the controller: pairs of runs differing only in these keys
#: ran on the same plant and signal (the paired comparisons of :mod:`orchestrator.analysis`).
CONTROLLER_KEYS = ("controller.type", "controller.use_dwell_time")

#: Environment for worker processes: one BLAS thread, so every executor computes alike.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


# -- canonical serialisation and run ids ---------------------------------------------


def _canonical_value(value: Any) -> Any:
    if isinstance(value, (bool, str)) or value is None:
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            raise ConfigurationError(f"value {value!r} is not finite; a run spec needs "
                                     "finite numbers")
        return value
    if isinstance(value, dict):
        return {str(k): _canonical_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_canonical_value(v) for v in value]
    raise ConfigurationError(f"value {value!r} of type {type(value).__name__} cannot be "
                             "part of a run spec")


def canonical_json(obj: Any) -> str:
    """Serialise ``obj`` canonically: sorted keys, no whitespace, exact float repr.

    Integers and floats stay distinct (``1`` is not ``1.0``), NumPy scalars become Python
    numbers, tuples become lists; NaN and infinity are refused.

    Examples
    --------
    >>> canonical_json({"b": 0.1, "a": [1, 2.0]})
    '{"a":[1,2.0],"b":0.1}'
    """
    return json.dumps(_canonical_value(obj), sort_keys=True, separators=(",", ":"),
                      ensure_ascii=True, allow_nan=False)


@functools.lru_cache(maxsize=1)
def package_version() -> str:
    """The installed ``swdelay`` version ("unknown" when run from a bare checkout)."""
    try:
        return importlib.metadata.version("swdelay")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def run_id_of(payload: dict) -> str:
    """sha256 hex digest of :func:`canonical_json` of a run payload."""
    return hashlib.sha256(canonical_json(payload).encode("ascii")).hexdigest()


# -- run specs ------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """One run: a scenario, overrides and (for a Monte Carlo sample) a seed and index.

    Parameters
    ----------
    scenario : str
        A shipped scenario name (``"paper"``) or the path of a TOML file.
    overrides : tuple of (str, value), or dict
        ``--set`` style overrides, e.g. ``(("plant.D", 1.05), ("controller.type", "U2"))``;
        stored sorted by key.
    seed : int, optional
        Root seed of the batch.
    sample : int, optional
        Monte Carlo sample index k: the run's switching signal is drawn at random (with the
        scenario's dwell bounds) from ``numpy.random.SeedSequence(seed).spawn(N)[k]``,
        which is the same for every N > k. Without it the scenario's own signal is used.
    """

    scenario: str
    overrides: tuple = ()
    seed: int | None = None
    sample: int | None = None

    def __post_init__(self) -> None:
        items = self.overrides.items() if isinstance(self.overrides, dict) else self.overrides
        pairs = tuple(sorted((str(k), v) for k, v in items))
        keys = [k for k, _ in pairs]
        if len(set(keys)) != len(keys):
            raise ConfigurationError(f"overrides: duplicate keys in {keys!r}")
        if self.sample is not None and self.seed is None:
            raise ConfigurationError("sample: a Monte Carlo sample needs a seed")
        object.__setattr__(self, "overrides", pairs)

    @property
    def override_dict(self) -> dict:
        """The overrides as a dict."""
        return dict(self.overrides)

    def with_overrides(self, **changes) -> RunSpec:
        """A copy with some overrides added or replaced (keys with dots via ``**{}``)."""
        merged = self.override_dict | changes
        return replace(self, overrides=tuple(merged.items()))

    def payload(self, *, scenario_sha256: str, fmu_sha256: str) -> dict:
        """The dict whose canonical JSON defines the run id (see :func:`run_id_of`).

        The scenario enters by the sha256 of its file, not its path, so moving a TOML file
        keeps the ids; editing it changes them. The package version is deliberately not
        part of it (an editable checkout and an installed wheel must agree); it is
        recorded as provenance instead.
        """
        return {"format": SPEC_FORMAT, "scenario_sha256": scenario_sha256,
                "overrides": self.override_dict, "seed": self.seed, "sample": self.sample,
                "fmu_sha256": fmu_sha256}

    def pair_key(self, scenario_sha256: str) -> str:
        """Digest shared by the runs that differ only in :data:`CONTROLLER_KEYS`."""
        rest = {k: v for k, v in self.overrides if k not in CONTROLLER_KEYS}
        return run_id_of({"scenario_sha256": scenario_sha256, "overrides": rest,
                          "seed": self.seed, "sample": self.sample})[:16]

    def signal_seed(self) -> np.random.SeedSequence | None:
        """``SeedSequence(seed).spawn(N)[sample]`` for any N > sample (None without one)."""
        if self.sample is None:
            return None
        return np.random.SeedSequence(self.seed, spawn_key=(int(self.sample),))


def montecarlo_specs(scenario: str, n: int, *, controllers: Sequence[str] = ("U1", "U2",
                     "exact"), seed: int = 0, no_dwell_too: bool = False,
                     overrides: dict | None = None) -> list[RunSpec]:
    """Specs of an ``n``-sample Monte Carlo over random dwell-admissible signals.

    Every controller of sample k runs on the same signal (same ``seed`` and ``sample``).
    With ``no_dwell_too`` the controllers that use dwell knowledge (registry flag
    ``uses_dwell_time``: U1, U2) also run without it (``controller.use_dwell_time = False``).

    Returns
    -------
    list of RunSpec
        Ordered by sample, then controller.
    """
    if n < 1:
        raise ConfigurationError(f"n: {n!r} is not >= 1")
    from controllers.registry import uses_dwell_time

    base = dict(overrides or {})
    dwell_switch = {ctrl: uses_dwell_time(ctrl) for ctrl in controllers}
    out = []
    for k in range(n):
        for ctrl in controllers:
            dwell = (True, False) if no_dwell_too and dwell_switch[ctrl] else (True,)
            for use in dwell:
                extra = {"controller.type": ctrl}
                if dwell_switch[ctrl]:
                    extra["controller.use_dwell_time"] = use
                out.append(RunSpec(scenario, tuple((base | extra).items()), seed, k))
    return out


def sweep_specs(scenario: str, grid: dict[str, Sequence], *,
                overrides: dict | None = None) -> list[RunSpec]:
    """Specs of the Cartesian product of ``grid`` (key -> values), last key fastest."""
    keys = list(grid)
    base = dict(overrides or {})
    combos = [dict()]
    for key in keys:
        combos = [c | {key: v} for c in combos for v in grid[key]]
    return [RunSpec(scenario, tuple((base | c).items())) for c in combos]


def parse_grid_values(text: str, typer: Callable[[str], Any] | None = None) -> list:
    """Values of one ``--grid`` entry.

    ``"a:b:n"`` is n evenly spaced floats from a to b inclusive (rounded to 12 significant
    digits, so ``0.9:1.1:21`` gives 0.94, not 0.9400000000000001); ``"v1,v2,..."`` is a
    list, each value typed by ``typer`` (default :func:`parse_literal`).
    """
    typer = typer or parse_literal
    parts = text.split(":")
    if len(parts) == 3 and "," not in text:
        try:
            lo, hi, num = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise ConfigurationError(f"--grid range {text!r}: expected start:stop:count") \
                from None
        if num < 1:
            raise ConfigurationError(f"--grid range {text!r}: count must be >= 1")
        return [float(f"{v:.12g}") for v in np.linspace(lo, hi, num)]
    return [typer(v.strip()) for v in text.split(",") if v.strip()]


def parse_literal(text: str) -> Any:
    """``"true"``/``"false"`` -> bool, then int, then float, else the string itself."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


# -- tasks and outcomes ----------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    """A prepared run, as shipped to a worker.

    Attributes
    ----------
    run_id : str
    spec : RunSpec
    fmu_path : str
        FMU file on the driver's machine; a worker without it rebuilds the FMU from
        ``info["dims"]`` and checks the sha256.
    fmu_sha256 : str
    info : dict
        ``controller``, ``use_dwell_time``, ``params`` (the overrides), ``pair_key``,
        ``dims`` and anything the runner wants to pass on.
    error : str
        Non-empty when the spec could not be prepared (it is then recorded as
        ``config_invalid`` without being dispatched).
    """

    run_id: str
    spec: RunSpec
    fmu_path: str = ""
    fmu_sha256: str = ""
    info: dict = field(default_factory=dict)
    error: str = ""


@dataclass
class Outcome:
    """What a worker returns for one attempt: the record and the result (if any)."""

    record: dict
    result: Any = None


class RunTimeout(Exception):  # noqa: N818 - the name says what happened
    """Raised inside a run by the watchdog when its wall-clock budget is spent."""


@contextlib.contextmanager
def watchdog(seconds: float | None):
    """Raise :class:`RunTimeout` in the calling thread after ``seconds`` of wall time.

    This interrupts Python code only (a C call returns first); the ``processes`` executor
    enforces its timeouts from the driver instead, by killing the worker.
    """
    if not seconds:
        yield
        return
    target = threading.get_ident()
    state = {"done": False}
    lock = threading.Lock()

    def fire():
        with lock:
            if not state["done"]:
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(target),
                                                           ctypes.py_object(RunTimeout))

    timer = threading.Timer(seconds, fire)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        with lock:
            state["done"] = True
        timer.cancel()


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def base_record(task: Task, status: str, error: str = "", attempts: int = 1) -> dict:
    """A record without results: identity, status, provenance."""
    info = task.info
    return {"run_id": task.run_id, "controller": info.get("controller"),
            "use_dwell_time": info.get("use_dwell_time"), "seed": task.spec.seed,
            "sample": task.spec.sample, "status": status, "J": None,
            "final_state_norm": None, "max_state_norm": None, "initial_state_norm": None,
            "decay_ratio": None, "stable": None if status == "ok" else False,
            "wall_s": None, "error": error, "attempts": attempts,
            "pair_key": info.get("pair_key"), "fmu_sha256": task.fmu_sha256,
            "host": socket.gethostname(), "pid": os.getpid(), "finished": _now(),
            "params": info.get("params", {}), "spec": task.spec.override_dict,
            "scenario": task.spec.scenario, "version": package_version()}


def _error_text(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    tail = traceback.format_exception(exc)[-3:]
    return text if isinstance(exc, (ConfigurationError, FMUError)) else \
        text + "\n" + "".join(tail)


def result_record(task: Task, result, wall_s: float) -> dict:
    """The record of a finished :class:`SimulationResult` (J only when ``ok``)."""
    status = result.status if result.status in STATUSES else "fmu_error"
    record = base_record(task, status, getattr(result, "message", "") or "")
    x = result.x
    if len(x):
        norms = np.linalg.norm(x, axis=1)
        finite = norms[np.isfinite(norms)]
        record.update(final_state_norm=float(norms[-1]), initial_state_norm=float(norms[0]),
                      max_state_norm=float(finite.max()) if finite.size else math.inf)
    if status == "ok":
        record["J"] = float(result.cost(task.info.get("cost_method", "exact")))
        record["decay_ratio"] = decay_ratio(result.time, x)
        record["stable"] = is_stable(result.time, x)
    record["wall_s"] = wall_s
    return record


def execute(task: Task, runner, timeout: float | None = None, attempt: int = 1) -> Outcome:
    """Run one task in this process and classify what happened; never raises.

    Parameters
    ----------
    task : Task
    runner : callable
        ``runner(task) -> SimulationResult``; it raises ConfigurationError for an invalid
        spec and FMUError for an FMU failure.
    timeout : float, optional
        In-process watchdog budget in seconds (see :func:`watchdog`).
    attempt : int
        Attempt number, copied into the record.
    """
    start = time.perf_counter()
    try:
        with watchdog(timeout):
            result = runner(task)
        record = result_record(task, result, time.perf_counter() - start)
    except RunTimeout:
        record, result = base_record(task, "timeout", f"no result after {timeout} s "
                                     "(in-process watchdog)"), None
    except ConfigurationError as exc:
        record, result = base_record(task, "config_invalid", _error_text(exc)), None
    except Exception as exc:  # noqa: BLE001 - any other failure of the run is recorded
        record, result = base_record(task, "fmu_error", _error_text(exc)), None
    record["attempts"] = attempt
    if record["wall_s"] is None:
        record["wall_s"] = time.perf_counter() - start
    return Outcome(record, result)


# -- executors --------------------------------------------------------------------------


def _died_record(task: Task, attempts: int, why: str) -> Outcome:
    return Outcome(base_record(task, "worker_died", why, attempts))


def run_serial(tasks: Sequence[Task], runner, *, timeout=None, **_) -> Iterator[Outcome]:
    """Yield the outcome of each task run in this process, in order."""
    for task in tasks:
        yield execute(task, runner, timeout)


def _worker_main(conn, runner) -> None:
    """Loop of a ``processes`` worker: say ready, then receive (task, attempt), send back
    the outcome, until told to stop (None) or the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
    conn.send("ready")
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg is None:
            return
        task, attempt = msg
        conn.send(execute(task, runner, None, attempt))


@dataclass
class _Slot:
    proc: Any
    conn: Any
    task: Task | None = None
    attempt: int = 0
    deadline: float = math.inf
    ready: bool = False
    lost: bool = False


MAX_START_UP_DEATHS = 5  # workers that die before saying "ready": a broken set-up


class ProcessPool:
    """Long-lived worker processes, one task at a time each, with outside supervision.

    The driver kills a worker whose run passes its deadline (``timeout``) and replaces
    any worker that dies; the run it held is retried up to ``retries`` more times, then
    recorded as ``worker_died``.
    """

    def __init__(self, workers: int, runner, *, timeout=None, retries=2):
        self.workers, self.runner = max(1, int(workers)), runner
        self.timeout, self.retries = timeout, retries
        self.ctx = multiprocessing.get_context("spawn")
        self.slots: list[_Slot] = []
        self.start_up_deaths = 0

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

    def _assign(self, slot: _Slot, queue: deque) -> None:
        task, attempt = queue.popleft()
        slot.task, slot.attempt = task, attempt
        slot.deadline = time.monotonic() + self.timeout if self.timeout else math.inf
        try:
            slot.conn.send((task, attempt))
        except (BrokenPipeError, OSError):
            slot.lost = True  # died before it got the task; handled as a death

    def _replace(self, slot: _Slot) -> None:
        if slot.proc.is_alive():
            slot.proc.kill()
        slot.proc.join()
        slot.conn.close()
        fresh = self._spawn()
        slot.proc, slot.conn, slot.task = fresh.proc, fresh.conn, None
        slot.ready = slot.lost = False

    def _on_death(self, slot: _Slot, queue: deque) -> Outcome | None:
        task, attempt, code = slot.task, slot.attempt, slot.proc.exitcode
        self._replace(slot)
        if attempt <= self.retries:
            log.warning("worker died (exit code %s) running %s; retry %d of %d",
                        code, task.run_id[:12], attempt, self.retries)
            queue.appendleft((task, attempt + 1))
            return None
        return _died_record(task, attempt, f"worker process died (exit code {code}) on "
                            f"each of {attempt} attempts")

    def _on_timeout(self, slot: _Slot) -> Outcome:
        task, attempt = slot.task, slot.attempt
        self._replace(slot)
        out = Outcome(base_record(task, "timeout", f"killed after {self.timeout} s "
                                  "(wall-clock timeout)", attempt))
        out.record["wall_s"] = float(self.timeout)
        return out

    def _poll(self, slot: _Slot, ready: set, queue: deque) -> Outcome | None:
        if slot.lost:
            return self._on_death(slot, queue)
        if slot.conn in ready:
            try:
                out = slot.conn.recv()
            except (EOFError, OSError):
                slot.proc.join(timeout=5)
                return self._on_death(slot, queue)
            slot.task = None
            return out
        if slot.proc.sentinel in ready or not slot.proc.is_alive():
            slot.proc.join(timeout=5)
            return self._on_death(slot, queue)
        if time.monotonic() > slot.deadline:
            return self._on_timeout(slot)
        return None

    def _start_up(self, slot: _Slot, ready: set) -> None:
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
            self._replace(slot)

    def run(self, tasks: Sequence[Task]) -> Iterator[Outcome]:
        """Yield one outcome per task, in completion order."""
        queue = deque((t, 1) for t in tasks)
        self.slots = [self._spawn() for _ in range(min(self.workers, len(queue)))]
        try:
            while queue or any(s.task for s in self.slots):
                yield from self._round(queue)
        finally:
            self.close()

    def _round(self, queue: deque) -> Iterator[Outcome]:
        for slot in self.slots:
            if slot.ready and slot.task is None and queue:
                self._assign(slot, queue)
        busy = [s for s in self.slots if s.task is not None]
        starting = [s for s in self.slots if not s.ready]
        watched = busy + starting
        wait_s = min([s.deadline for s in busy] + [time.monotonic() + 1.0])
        ready = set(mp_wait([s.conn for s in watched] + [s.proc.sentinel for s in watched],
                            timeout=max(0.0, wait_s - time.monotonic())))
        for slot in starting:
            self._start_up(slot, ready)
        for slot in busy:
            out = self._poll(slot, ready, queue)
            if out is not None:
                yield out


def run_processes(tasks, runner, *, workers=None, timeout=None, retries=2, **_):
    """Yield outcomes from a :class:`ProcessPool` of ``workers`` (default: CPU count)."""
    pool = ProcessPool(workers or os.cpu_count() or 1, runner, timeout=timeout,
                       retries=retries)
    yield from pool.run(tasks)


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


@contextlib.contextmanager
def dask_client(workers=None, scheduler=None):
    """A ``distributed.Client``: to ``scheduler``, or to a new single-threaded LocalCluster.

    The LocalCluster is created with ``allowed-failures = 0`` so that every worker death
    comes back to the driver as ``KilledWorker`` and is counted against ``retries``, and
    with ``worker-saturation = 1.0`` so that a worker holds only the task it runs (a
    death then charges no queued bystander). An existing scheduler keeps its own
    settings (each of our retries then allows its ``allowed-failures`` deaths more).
    """
    import dask
    from distributed import Client, LocalCluster

    with _quiet_distributed():
        if scheduler:
            with Client(scheduler) as client:
                yield client
            return
        with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                              "distributed.scheduler.worker-saturation": 1.0,
                              "distributed.nanny.pre-spawn-environ": WORKER_ENV}):
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.CRITICAL)
        with cluster, Client(cluster) as client:
            yield client


def run_dask(tasks, runner, *, workers=None, scheduler=None, timeout=None, retries=2, **_):
    """Yield outcomes of tasks run on a Dask cluster (see :func:`dask_client`)."""
    from distributed import as_completed

    with dask_client(workers, scheduler) as client:
        def submit(task, attempt):
            fut = client.submit(execute, task, runner, timeout, attempt, pure=False,
                                key=f"swdelay-{task.run_id[:20]}-{attempt}")
            jobs[fut.key] = (task, attempt)
            return fut

        jobs: dict[str, tuple[Task, int]] = {}
        pending = as_completed([submit(t, 1) for t in tasks])
        for fut in pending:
            task, attempt = jobs.pop(fut.key)
            try:
                yield fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, lost connections
                if attempt <= retries:
                    log.warning("dask task %s failed (%s); retry %d of %d",
                                task.run_id[:12], type(exc).__name__, attempt, retries)
                    pending.add(submit(task, attempt + 1))
                else:
                    yield _died_record(task, attempt, f"{type(exc).__name__}: {exc}")
            finally:
                fut.release()


_EXECUTORS = {"serial": run_serial, "processes": run_processes, "dask": run_dask}


# -- run_batch --------------------------------------------------------------------------


@dataclass
class BatchReport:
    """What :func:`run_batch` did.

    Attributes
    ----------
    out_dir : pathlib.Path
    total : int
        Distinct run ids in the batch.
    skipped : int
        Already complete in ``out_dir`` (resume).
    executed : int
        Runs recorded by this call.
    statuses : collections.Counter
        Status counts over the whole batch (skipped runs included).
    wall_s : float
        Wall time of the execution phase.
    run_ids : list of str
        The batch's run ids, in spec order.
    """

    out_dir: Path
    total: int
    skipped: int
    executed: int
    statuses: Counter
    wall_s: float
    run_ids: list

    @property
    def throughput(self) -> float:
        """Runs recorded per second of wall time (0 when nothing ran)."""
        return self.executed / self.wall_s if self.executed and self.wall_s > 0 else 0.0

    def line(self) -> str:
        """The closing line of the CLI: counts, statuses and throughput."""
        counts = ", ".join(f"{k} {v}" for k, v in sorted(self.statuses.items()))
        return (f"{self.executed} runs in {self.wall_s:.1f} s = {self.throughput:.2f} runs/s "
                f"({self.skipped} already complete; {self.total} in batch: {counts}) "
                f"-> {self.out_dir}")


def prepare_tasks(specs: Iterable[RunSpec], runner) -> list[Task]:
    """Prepare each spec with ``runner.prepare``, dropping duplicate run ids."""
    seen, tasks = set(), []
    for spec in specs:
        task = runner.prepare(spec)
        if task.run_id not in seen:
            seen.add(task.run_id)
            tasks.append(task)
    return tasks


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit="run", disable=not enabled or total == 0,
                file=sys.stderr, dynamic_ncols=True, smoothing=0.1)


def run_batch(specs: Iterable[RunSpec], executor: str = "serial", workers: int | None = None,
              scheduler: str | None = None, out_dir=".", retries: int = 2,
              timeout: float | None = None, progress: bool = False, runner=None,
              rerun: Sequence[str] = ()) -> BatchReport:
    """Run every spec without a complete record in ``out_dir`` and record the results.

    Parameters
    ----------
    specs : iterable of RunSpec
    executor : {"serial", "processes", "dask"}
    workers : int, optional
        Worker processes (default: CPU count); ignored by ``"serial"`` and with
        ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``executor="dask"`` only).
    out_dir : path
        Batch directory (see :mod:`orchestrator.store` for the layout).
    retries : int
        Extra attempts for a run whose worker died; model errors are never retried.
    timeout : float, optional
        Wall-clock budget per run in seconds (``timeout`` status when exceeded).
    progress : bool
        Show a tqdm progress bar on stderr.
    runner : object, optional
        ``prepare(spec) -> Task`` on the driver and ``runner(task) -> SimulationResult``
        on the workers; default :class:`ScenarioRunner`.
    rerun : sequence of str
        Statuses whose existing records are run again (e.g. ``("worker_died",
        "timeout")``); by default every record is final.

    Returns
    -------
    BatchReport
    """
    if executor not in EXECUTORS:
        raise ConfigurationError(f"executor: {executor!r} is not one of {EXECUTORS}")
    if scheduler and executor != "dask":
        raise ConfigurationError("scheduler: only valid with executor='dask'")
    if retries < 0:
        raise ConfigurationError(f"retries: {retries!r} is not >= 0")
    runner = runner or ScenarioRunner()
    store = RunStore(out_dir)
    with store.lock():
        store.clean_temp()
        tasks = prepare_tasks(specs, runner)
        ids = [t.run_id for t in tasks]
        done = {rid: r for rid, r in store.records(ids).items() if r["status"] not in rerun}
        todo = [t for t in tasks if t.run_id not in done]
        statuses = Counter(r["status"] for r in done.values())
        try:
            wall = _execute(store, todo, executor, runner, statuses, progress,
                            dict(workers=workers, scheduler=scheduler, timeout=timeout,
                                 retries=retries))
        finally:
            store.write_summary()
    return BatchReport(store.root, len(tasks), len(done), len(todo), statuses, wall, ids)


def _execute(store: RunStore, todo: list[Task], executor: str, runner, statuses: Counter,
             progress: bool, options: dict) -> float:
    invalid = [t for t in todo if t.error]
    runnable = [t for t in todo if not t.error]
    start = time.perf_counter()
    with _progress(len(todo), progress) as bar:
        outcomes = _EXECUTORS[executor](runnable, runner, **options) if runnable else ()
        for out in itertools.chain(_invalid_outcomes(invalid), outcomes):
            store.commit(out.record, out.result)
            statuses[out.record["status"]] += 1
            bar.update(1)
            bad = {k: v for k, v in statuses.items() if k != "ok"}
            if bad:
                bar.set_postfix(bad, refresh=False)
    return time.perf_counter() - start


def _invalid_outcomes(tasks: list[Task]) -> Iterator[Outcome]:
    for task in tasks:
        out = Outcome(base_record(task, "config_invalid", task.error))
        out.record["wall_s"] = 0.0
        yield out


# -- the default runner: scenario -> FMU -> CoSimulation ---------------------------------


class ScenarioRunner:
    """Prepare and simulate run specs with the orchestrator's public API.

    ``prepare`` (driver side) loads the scenario, applies the overrides, locates or
    builds the plant FMU and computes the run id; ``__call__`` (worker side) simulates one
    task, reusing one :class:`~orchestrator.cosim.CoSimulation` per FMU sha256 in each
    worker process.
    """

    def prepare(self, spec: RunSpec) -> Task:
        """Return the :class:`Task` of ``spec`` (with ``error`` set if it is invalid)."""
        return prepare_spec(spec)

    def __call__(self, task: Task):
        return simulate_task(task)


def _invalid_task(spec: RunSpec, exc: ConfigurationError, scenario_sha256: str = "") -> Task:
    payload = spec.payload(scenario_sha256=scenario_sha256, fmu_sha256="")
    info = {"params": spec.override_dict, "pair_key": spec.pair_key(scenario_sha256),
            "controller": spec.override_dict.get("controller.type"),
            "use_dwell_time": spec.override_dict.get("controller.use_dwell_time")}
    return Task(run_id_of(payload), spec, "", "", info, _error_text(exc))


_FMU_CACHE: dict[tuple[int, int, int], tuple[str, str]] = {}


def plant_fmu(dims: tuple[int, int, int]) -> tuple[str, str]:
    """(path, sha256) of the plant FMU with dimensions (n, m, p), built once per process."""
    if dims not in _FMU_CACHE:
        from fmus.build import build_plant_fmu

        path = build_plant_fmu(*dims)
        _FMU_CACHE[dims] = (str(path), sha256_file(path))
    return _FMU_CACHE[dims]


def _signal_file_sha(scenario) -> str:
    cfg = scenario.signal_config
    if cfg.file is None:
        return ""
    path = Path(cfg.file)
    if not path.is_absolute() and scenario.base_dir is not None:
        path = Path(scenario.base_dir) / path
    return sha256_file(path)


def load_scenario(spec: RunSpec):
    """The validated :class:`~orchestrator.scenario.Scenario` of a spec (overrides applied).

    A Monte Carlo sample also needs the dwell bounds ``signal.tau_d`` and
    ``signal.tau_bar_d`` (its signal is drawn with them).
    """
    from orchestrator.scenario import Scenario

    scenario = Scenario.load(spec.scenario, spec.override_dict)
    cfg = scenario.signal_config
    if spec.sample is not None and (cfg.tau_d is None or cfg.tau_bar_d is None):
        raise ConfigurationError("signal.tau_d, signal.tau_bar_d: a Monte Carlo sample "
                                 "draws its signal with these dwell bounds; set both")
    return scenario


def prepare_spec(spec: RunSpec) -> Task:
    """Driver side of :class:`ScenarioRunner`: resolve, locate the FMU, compute the id.

    An invalid spec still gets a deterministic run id (with empty FMU and, if the file
    cannot be found, scenario digests) and a Task with ``error`` set.
    """
    from orchestrator.scenario import resolve_source

    try:
        scenario_sha = sha256_file(resolve_source(spec.scenario))
    except ConfigurationError as exc:
        return _invalid_task(spec, exc)
    try:
        scenario = load_scenario(spec)
        fmu_path, fmu_sha = plant_fmu(scenario.plant.dims)
        signal_sha = "" if spec.sample is not None else _signal_file_sha(scenario)
    except (ConfigurationError, FMUError, OSError) as exc:
        return _invalid_task(spec, exc, scenario_sha)
    payload = spec.payload(scenario_sha256=scenario_sha, fmu_sha256=fmu_sha)
    if signal_sha:
        payload["signal_sha256"] = signal_sha
    c = scenario.controller_config
    info = {"controller": c.type, "use_dwell_time": c.use_dwell_time,
            "params": spec.override_dict, "pair_key": spec.pair_key(scenario_sha),
            "dims": scenario.plant.dims, "cost_method": "exact"}
    return Task(run_id_of(payload), spec, fmu_path, fmu_sha, info)


def monte_carlo_signal(scenario, spec: RunSpec):
    """The random switching signal of Monte Carlo sample ``spec.sample``.

    Dwell times uniform (in whole steps) on [tau_d, tau_bar_d], drawn over [0, T + D_c]
    so that the exact predictor's look-ahead also sees an admissible signal, from the
    generator ``default_rng(SeedSequence(seed).spawn(N)[sample])``.
    """
    from orchestrator.signals import SwitchingSignal

    cfg, sim = scenario.signal_config, scenario.simulation
    rng = np.random.default_rng(spec.signal_seed())
    return SwitchingSignal.random(scenario.n_modes, cfg.tau_d, cfg.tau_bar_d,
                                  sim.T + scenario.controller_delay, rng, grid=sim.h)


_COSIMS: dict[str, Any] = {}


def cosimulation(task: Task):
    """This process's :class:`~orchestrator.cosim.CoSimulation` for the task's FMU.

    One FMU extraction and one instance per FMU sha256 and process, reused across runs
    (``CoSimulation.run`` resets it). A worker that cannot see the driver's file (another
    machine) builds the FMU itself; a different sha256 is an FMUError.
    """
    if task.fmu_sha256 not in _COSIMS:
        from orchestrator.cosim import CoSimulation

        path = task.fmu_path
        if not Path(path).is_file() or sha256_file(path) != task.fmu_sha256:
            path, sha = plant_fmu(tuple(task.info["dims"]))
            if sha != task.fmu_sha256:
                raise FMUError(f"plant FMU on {socket.gethostname()} has sha256 {sha}; the "
                               f"batch expects {task.fmu_sha256} (different sources?)")
        _COSIMS[task.fmu_sha256] = CoSimulation(path)
    return _COSIMS[task.fmu_sha256]


def simulate_task(task: Task):
    """Worker side of :class:`ScenarioRunner`: simulate one task, return the result."""
    scenario = load_scenario(task.spec)
    signal = (monte_carlo_signal(scenario, task.spec) if task.spec.sample is not None
              else scenario.signal())
    controller = scenario.controller(signal=signal)
    sim = scenario.simulation
    return cosimulation(task).run(controller, signal, sim.h, sim.T,
                                  start_values=scenario.start_values(),
                                  timeout=sim.timeout, attrs={"run_id": task.run_id})
