"""Tasks as shipped to workers, and what a worker sends back: a compact record.

A :class:`Task` carries everything its run needs (the scenario's content, not a path)
and the identities its run id was computed from; :meth:`Task.verify` recomputes the id on
the worker before anything runs. :func:`execute` runs one task and never raises: it
returns an :class:`Outcome` with the run's record (J by both quadratures, stability
metrics, norms, status, provenance) and, for the ``decimated`` and ``full`` storage
levels, the time series as Parquet bytes (made on the worker, written by the driver).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import os
import socket
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from orchestrator.batch.identity import code_identity
from orchestrator.batch.spec import RunSpec, digest_of, run_id_of
from orchestrator.results import (
    decay_ratio,
    is_stable,
    squared_norms,
    state_norms,
    trapezoid_cost,
)
from orchestrator.store import STATUSES
from swdelay.constants import STORE_LEVELS
from swdelay.errors import ConfigurationError, FMUError

#: Rows kept by the ``decimated`` storage level (every k-th row, plus the last one).
DECIMATED_ROWS = 1000


class MismatchError(RuntimeError):
    """The worker's code, FMU or scenario content is not what the run id describes."""


class RunTimeout(Exception):  # noqa: N818 - the name says what happened
    """Raised inside a run by the watchdog when its wall-clock budget is spent."""


@dataclass(frozen=True)
class Task:
    """A prepared run, as shipped to a worker.

    Attributes
    ----------
    run_id : str
        ``run_id_of(spec.payload(...))`` of the fields below.
    spec : RunSpec
    scenario_sha256 : str
        Digest of ``content``.
    content : dict
        The scenario as parsed (a signal file inlined), without the overrides; the worker
        applies ``spec.overrides`` itself and never reads a file.
    fmu : str
        Plant FMU identity (:func:`~orchestrator.batch.identity.fmu_identity`).
    code : dict
        Code identity (:func:`~orchestrator.batch.identity.code_identity`).
    info : dict
        ``controller``, ``use_dwell_time``, ``dims`` and anything the runner wants to pass
        on; may be one dict shared by every task of the same scenario and overrides.
        ``params`` and ``pair_key`` default to ``spec.override_dict`` and
        ``spec.pair_key(scenario_sha256)``, computed when the record is made.
    store : str
        Storage level (:data:`swdelay.constants.STORE_LEVELS`).
    """

    run_id: str
    spec: RunSpec
    scenario_sha256: str
    content: dict = field(default_factory=dict)
    fmu: str = ""
    code: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    store: str = "summary"

    @classmethod
    def make(cls, spec: RunSpec, content: dict, fmu: str, info: dict,
             scenario_sha256: str | None = None, store: str = "summary") -> Task:
        """Build a task and its run id from a spec, the scenario content and identities."""
        sha = digest_of(content) if scenario_sha256 is None else scenario_sha256
        code = code_identity()
        run_id = spec.run_id(scenario_sha256=sha, fmu=fmu, code=code)
        return cls(run_id, spec, sha, content, fmu, code, info, store)

    def with_store(self, store: str) -> Task:
        """The same run with another storage level (not part of the run id)."""
        if store not in STORE_LEVELS:
            raise ConfigurationError(f"store: {store!r} is not one of {STORE_LEVELS}")
        return Task(self.run_id, self.spec, self.scenario_sha256, self.content, self.fmu,
                    self.code, self.info, store)

    def verify(self) -> None:
        """Check on the worker that this task is what its run id says.

        Raises
        ------
        MismatchError
            When the worker's code differs from the driver's, the content does not match
            its digest, or the id does not match the payload.
        """
        mine = code_identity()
        if mine != self.code:
            raise MismatchError(
                f"worker {socket.gethostname()} runs swdelay {mine['version']} with code "
                f"sha256 {mine['sha256'][:12]}; the batch needs {self.code.get('version')} "
                f"{str(self.code.get('sha256'))[:12]} (install the same swdelay there)")
        if self.content and _content_digest(self.content) != self.scenario_sha256:
            raise MismatchError(f"scenario content does not match its digest "
                                f"{self.scenario_sha256[:12]}")
        payload = self.spec.payload(scenario_sha256=self.scenario_sha256, fmu=self.fmu,
                                    code=self.code)
        if run_id_of(payload) != self.run_id:  # the slow, generic way: an independent check
            raise MismatchError(f"run id {self.run_id[:12]} does not match its payload")


_DIGESTS: dict[int, tuple[dict, str]] = {}


def _content_digest(content: dict) -> str:
    """``digest_of(content)``, computed once per content object in this process.

    The tasks of one chunk share their scenario's content object after unpickling; the
    object is kept referenced here, so its id cannot be reused by another. Nothing in a
    worker changes a task's content (``scenario_of`` applies overrides to a copy).
    """
    hit = _DIGESTS.get(id(content))
    if hit is not None and hit[0] is content:
        return hit[1]
    if len(_DIGESTS) > 256:
        _DIGESTS.clear()
    sha = digest_of(content)
    _DIGESTS[id(content)] = (content, sha)
    return sha


@dataclass
class Outcome:
    """What a worker returns for one attempt: the record and the series bytes (if kept)."""

    record: dict
    data: bytes | None = None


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
    """A record without results: identity (with the spec's ``engine``), status, provenance."""
    info = task.info
    return {"run_id": task.run_id, "controller": info.get("controller"),
            "use_dwell_time": info.get("use_dwell_time"), "seed": task.spec.seed,
            "sample": task.spec.sample, "engine": task.spec.engine, "status": status,
            "J": None, "J_trapezoid": None,
            "final_state_norm": None, "max_state_norm": None, "initial_state_norm": None,
            "decay_ratio": None, "stable": None if status == "ok" else False,
            "wall_s": None, "error": error, "attempts": attempts,
            "pair_key": info.get("pair_key") or task.spec.pair_key(task.scenario_sha256),
            "fmu_sha256": info.get("fmu_sha256"),
            "host": socket.gethostname(), "pid": os.getpid(), "finished": _now(),
            "params": info["params"] if "params" in info else task.spec.override_dict,
            "scenario": task.spec.scenario,
            "scenario_sha256": task.scenario_sha256, "version": task.code.get("version"),
            "store": task.store, "attrs": {}}


def _error_text(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    if isinstance(exc, (ConfigurationError, FMUError, MismatchError)):
        return text
    return text + "\n" + "".join(traceback.format_exception(exc)[-3:])


def _compact_attrs(attrs: dict) -> dict:
    """The run's scalar attrs (h, T, controller settings...); arrays stay in the series."""
    return {k: v for k, v in attrs.items()
            if isinstance(v, (str, int, float, bool)) or v is None}


def result_record(task: Task, result, wall_s: float) -> dict:
    """The record of a finished :class:`~orchestrator.results.SimulationResult`.

    J (141) by the exact and the trapezoid quadrature (only when ``ok``), the decay ratio
    and :func:`~orchestrator.results.is_stable` verdict, the initial, final and peak state
    norms.
    """
    status = result.status if result.status in STATUSES else "fmu_error"
    record = base_record(task, status, getattr(result, "message", "") or "")
    record["attrs"] = _compact_attrs(result.attrs)
    record["fmu_sha256"] = result.attrs.get("fmu_sha256", record["fmu_sha256"])
    x, norms = result.x, None
    if len(x):
        squared = squared_norms(x)      # once, for the norms and the trapezoid J
        norms = state_norms(x, squared=squared)
        finite = norms[np.isfinite(norms)]
        record.update(final_state_norm=float(norms[-1]), initial_state_norm=float(norms[0]),
                      max_state_norm=float(finite.max()) if finite.size else math.inf)
    if status == "ok":
        record["J"] = float(result.cost(task.info.get("cost_method", "exact")))
        T, time_ = task.info.get("T"), result.time
        # = result.cost("trapezoid"), bit for bit (tests/engine/test_record_path.py)
        record["J_trapezoid"] = float(trapezoid_cost(time_, x, result.u, squared))
        ratio = decay_ratio(time_, x, T, norms=norms)
        record["decay_ratio"] = ratio
        record["stable"] = is_stable(time_, x, T, norms=norms, ratio=ratio)
    record["wall_s"] = wall_s
    return record


def series_bytes(result, level: str) -> bytes | None:
    """The result's time series as Parquet bytes for storage ``level`` (None: not kept)."""
    if level == "summary" or result is None or not len(result.df):
        return None
    if level == "decimated" and len(result.df) > DECIMATED_ROWS + 1:
        step = math.ceil((len(result.df) - 1) / DECIMATED_ROWS)
        rows = sorted(set(range(0, len(result.df), step)) | {len(result.df) - 1})
        result = type(result)(result.df.iloc[rows].reset_index(drop=True), result.attrs,
                              result.status, result.message)
    with tempfile.TemporaryDirectory(prefix="swdelay-series-") as tmp:
        path = Path(tmp) / "run.parquet"
        result.to_parquet(path)
        return path.read_bytes()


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
    data = None
    try:
        task.verify()
        with watchdog(timeout):
            result = runner(task)
        record = result_record(task, result, time.perf_counter() - start)
        data = series_bytes(result, task.store)
    except RunTimeout:
        record = base_record(task, "timeout", f"no result after {timeout} s "
                             "(in-process watchdog)")
    except MismatchError as exc:
        record = base_record(task, "mismatch", _error_text(exc))
    except ConfigurationError as exc:
        record = base_record(task, "config_invalid", _error_text(exc))
    except Exception as exc:  # noqa: BLE001 - any other failure of the run is recorded
        record = base_record(task, "fmu_error", _error_text(exc))
    record["attempts"] = attempt
    if record["wall_s"] is None:
        record["wall_s"] = time.perf_counter() - start
    return Outcome(record, data)


@functools.cache
def warm_up() -> None:
    """Pay a worker's one-off costs before its first run's timeout starts: hashing the
    sources (the code identity), importing pyarrow's Parquet writer and scipy.signal,
    which the pole placement of a scenario's gains needs (about a second each, several
    on a loaded machine; before, scipy.signal was imported inside the first run, so that
    a ``--timeout`` of a second killed every first run). A worker's first run of a
    scenario still builds its design and FMU instance (0.2 s for the paper's)."""
    code_identity()
    import pyarrow.parquet  # noqa: F401
    import scipy.signal  # noqa: F401


def execute_chunk(tasks: list[Task], runner, timeout: float | None, attempt: int
                  ) -> list[Outcome]:
    """:func:`execute` each task of a chunk (one Dask task runs several short runs)."""
    warm_up()
    return [execute(t, runner, timeout, attempt) for t in tasks]


def died_outcome(task: Task, attempts: int, why: str) -> Outcome:
    """The record of a run whose worker died on every attempt."""
    return Outcome(base_record(task, "worker_died", why, attempts))


def timeout_outcome(task: Task, attempts: int, seconds: float) -> Outcome:
    """The record of a run killed by the driver after ``seconds``."""
    out = Outcome(base_record(task, "timeout", f"killed after {seconds} s "
                              "(wall-clock timeout)", attempts))
    out.record["wall_s"] = float(seconds)
    return out

