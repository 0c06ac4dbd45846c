"""``swdelay sweep``, ``swdelay montecarlo`` and ``swdelay summarize``.

Examples
--------
::

    swdelay sweep paper --grid plant.D=0.9:1.1:21 --grid controller.type=U1,U2 --out sweep/
    swdelay montecarlo paper -n 1000 --controllers U1,U2,exact --no-dwell-too --seed 1 \\
        --executor processes --workers 2 --out mc/
    swdelay summarize mc/

Bad input (unknown controller, a controller ``--engine compiled`` cannot run, invalid grid
value, unusable scheduler, a directory that holds another batch) ends with one line on
stderr and exit code 2 before anything runs;
Ctrl-C ends with one line and exit code 130, leaving a directory that the same command
resumes.
"""

from __future__ import annotations

import argparse
import sqlite3
import sys
from pathlib import Path

from swdelay.constants import ENGINES, STORE_LEVELS
from swdelay.errors import ConfigurationError


def register(subparsers) -> None:
    """Add the ``sweep``, ``montecarlo`` and ``summarize`` sub-commands."""
    sweep = subparsers.add_parser(
        "sweep", help="run a parameter grid of one scenario",
        description="Run the Cartesian product of the --grid values (resumable: runs "
        "already recorded in --out are skipped).")
    sweep.add_argument("--grid", action="append", default=[], metavar="KEY=VALUES",
                       help="KEY=start:stop:count (floats, inclusive) or KEY=v1,v2,...; "
                       "repeatable")
    _common(sweep, store="full")
    sweep.set_defaults(func=cmd_sweep)

    mc = subparsers.add_parser(
        "montecarlo", help="run controllers on random dwell-time-admissible signals",
        description="Draw N random switching signals with the scenario's dwell bounds "
        "(signal.tau_d, signal.tau_bar_d) and run every controller on each of them.")
    mc.add_argument("-n", type=int, required=True, help="number of random signals")
    mc.add_argument("--controllers", default="U1,U2,exact",
                    help="comma-separated controller types (default U1,U2,exact)")
    mc.add_argument("--no-dwell-too", action="store_true",
                    help="also run U1 and U2 without dwell-time knowledge")
    mc.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    _common(mc, store="summary")
    mc.set_defaults(func=cmd_montecarlo)

    summ = subparsers.add_parser(
        "summarize", help="statistics, paired comparisons and figures of a batch directory")
    summ.add_argument("dir", help="batch directory (with records.sqlite and runs.parquet)")
    summ.set_defaults(func=cmd_summarize)


def _common(parser: argparse.ArgumentParser, store: str) -> None:
    parser.add_argument("scenario", help="scenario TOML file or shipped name (e.g. paper)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        dest="overrides", help="scenario override applied to every run")
    parser.add_argument("--out", required=True, help="batch directory")
    parser.add_argument("--executor", choices=("serial", "processes", "dask"),
                        default="processes", help="where runs execute (default processes)")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: number of CPUs)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="existing Dask scheduler, e.g. tcp://head:8786 (--executor dask)")
    parser.add_argument("--retries", type=int, default=2,
                        help="extra attempts for a run whose worker died (default 2)")
    parser.add_argument("--timeout", type=float, default=None,
                        help="wall-clock limit per run in seconds")
    parser.add_argument("--connect-timeout", type=float, default=10.0, metavar="SECONDS",
                        help="seconds to reach --scheduler and to wait for a worker "
                        "(default 10)")
    parser.add_argument("--rerun-failed", nargs="?", const="all", default=None,
                        metavar="STATUS,...",
                        help="run again every run whose status is not ok, or only those "
                        "with the given statuses (e.g. worker_died,timeout)")
    parser.add_argument("--engine", choices=ENGINES, default="python",
                        help="the loop of every run: python (the reference; default) or "
                             "compiled (the whole run in one C call; swdelay's predictor "
                             "controllers). Part of the run id")
    parser.add_argument("--store", choices=STORE_LEVELS, default=store,
                        help="what is kept per run besides its record: summary (J, "
                        "stability, norms), decimated (+ about 1000 rows of the series) or "
                        f"full (+ every row); default {store}")
    parser.add_argument("--verify", action="store_true",
                        help="check the sha256 of every stored series file before resuming")
    parser.add_argument("--append", action="store_true",
                        help="allow adding this batch to a directory made by another one")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _kind(key: str):
    """The schema kind of an override key (``None`` when the key is unknown)."""
    from orchestrator.scenario import SCHEMA

    node = SCHEMA
    for piece in key.split("."):
        name = piece.split("[")[0]
        if not isinstance(node, dict) or name not in node:
            return None
        node = node[name]
        node = node[0] if isinstance(node, tuple) else node
    return node


def typed_override(key: str, text: str):
    """Type one ``KEY=VALUE`` by the scenario schema; numbers become floats.

    A ``number`` key always gets a float so that ``plant.D=1`` and ``plant.D=1.0`` are the
    same run (same run id).
    """
    from orchestrator.scenario import parse_override

    _, value = parse_override(f"{key}={text}")
    if _kind(key) == "number" and isinstance(value, int):
        value = float(value)
    return value


def parse_overrides(items: list[str]) -> dict:
    """``--set`` items -> {key: typed value}."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigurationError(f"--set {item!r}: expected KEY=VALUE")
        key, text = (s.strip() for s in item.split("=", 1))
        out[key] = typed_override(key, text)
    return out


def parse_grid(items: list[str]) -> dict[str, list]:
    """``--grid`` items -> {key: [typed values]} (see ``batch.parse_grid_values``)."""
    from orchestrator.batch import parse_grid_values

    grid = {}
    for item in items:
        if "=" not in item:
            raise ConfigurationError(f"--grid {item!r}: expected KEY=VALUES")
        key, text = (s.strip() for s in item.split("=", 1))
        if key in grid:
            raise ConfigurationError(f"--grid {key}: given twice")
        try:
            values = parse_grid_values(text, lambda v, k=key: typed_override(k, v))
        except ConfigurationError as exc:
            raise ConfigurationError([m.replace("--set ", "--grid ", 1)
                                      for m in exc.problems]) from None
        if _kind(key) == "number":
            values = [float(v) for v in values]
        grid[key] = values
    return grid


def _rerun_statuses(text: str | None) -> tuple[str, ...]:
    from orchestrator.store import STATUSES

    if text is None:
        return ()
    if text == "all":
        return tuple(s for s in STATUSES if s != "ok")
    return tuple(s.strip() for s in text.split(",") if s.strip())


def _run(specs, args, batch: dict, runner=None) -> int:
    from orchestrator.batch import run_batch

    report = run_batch(specs, runner=runner, executor=args.executor, workers=args.workers,
                       scheduler=args.scheduler, out_dir=args.out, retries=args.retries,
                       timeout=args.timeout, progress=not args.no_progress,
                       rerun=_rerun_statuses(args.rerun_failed), store=args.store,
                       verify=args.verify, batch=batch, append=args.append,
                       connect_timeout=args.connect_timeout)
    print(report.line())
    return 0


def _recorded(out) -> int:
    from orchestrator.store import DB_NAME, RunStore

    try:
        with RunStore(out, create=False) as store:
            return store.count()
    except Exception:  # noqa: BLE001 - only for the interruption message
        return 0 if not (Path(out) / DB_NAME).exists() else -1


def _guarded(command):
    def wrapper(args) -> int:
        try:
            return command(args)
        except ConfigurationError as exc:
            print(f"swdelay {args.command}: {exc}", file=sys.stderr)
            return 2
        except sqlite3.DatabaseError as exc:   # damage found after the database opened
            from orchestrator.store import DB_NAME, damaged_database

            folder = getattr(args, "out", None) or getattr(args, "dir", ".")
            print(f"swdelay {args.command}: {damaged_database(Path(folder) / DB_NAME, exc)}",
                  file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            out = getattr(args, "out", None)
            where = f"; {_recorded(out)} runs recorded in {out}, the same command resumes" \
                if out else ""
            print(f"swdelay {args.command}: interrupted{where}", file=sys.stderr)
            return 130
    wrapper.__doc__ = command.__doc__
    return wrapper


@_guarded
def cmd_sweep(args) -> int:
    """Run a parameter grid."""
    from orchestrator.batch import sweep_specs

    if not args.grid:
        raise ConfigurationError("--grid: give at least one KEY=VALUES")
    grid, overrides = parse_grid(args.grid), parse_overrides(args.overrides)
    runner = check_grid_values(args.scenario, grid, overrides)
    specs = sweep_specs(args.scenario, grid, overrides=overrides, engine=args.engine)
    batch = {"command": "sweep", "scenario": runner.content(args.scenario)[1],
             "grid": grid, "overrides": overrides, "engine": args.engine}
    return _run(specs, args, batch, runner)


def check_grid_values(scenario: str, grid: dict, overrides: dict):
    """Validate each ``--grid`` value on its own, naming the flag; return the runner.

    Raises
    ------
    ConfigurationError
        ``--grid KEY=VALUE: why`` for every invalid value.
    """
    from orchestrator.batch import RunSpec, ScenarioRunner, check_controllers

    runner = ScenarioRunner()
    problems = []
    for key, values in grid.items():
        if key == "controller.type":
            check_controllers(values, "--grid controller.type")
        for value in values:
            try:
                runner.prepare(RunSpec(scenario, overrides | {key: value}))
            except ConfigurationError as exc:
                if "scenario " in exc.problems[0] and "no such file" in exc.problems[0]:
                    raise
                problems += [f"--grid {key}={value}: {m}" for m in exc.problems]
    if problems:
        raise ConfigurationError(problems)
    return runner


@_guarded
def cmd_montecarlo(args) -> int:
    """Run a Monte Carlo over random switching signals."""
    from orchestrator.batch import montecarlo_specs, scenario_content
    from orchestrator.batch.spec import digest_of

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    overrides = parse_overrides(args.overrides)
    specs = montecarlo_specs(args.scenario, args.n, controllers=controllers, seed=args.seed,
                             no_dwell_too=args.no_dwell_too, overrides=overrides,
                             engine=args.engine)
    batch = {"command": "montecarlo", "scenario": digest_of(scenario_content(args.scenario)),
             "seed": args.seed, "overrides": overrides, "engine": args.engine}
    return _run(specs, args, batch)


@_guarded
def cmd_summarize(args) -> int:
    """Write summary.md and figures into a batch directory and print the table."""
    from orchestrator.analysis import summarize

    summary = summarize(args.dir)
    for run_id, why in summary.unreadable.items():
        print(f"swdelay summarize: unreadable record {run_id}: {why}", file=sys.stderr)
    print(summary.markdown)
    print(f"written: {', '.join(str(p) for p in summary.files)}")
    return 0
