"""``swdelay sweep``, ``swdelay montecarlo`` and ``swdelay summarize``.

Examples
--------
::

    swdelay sweep paper --grid plant.D=0.9:1.1:21 --grid controller.type=U1,U2 --out sweep/
    swdelay montecarlo paper -n 1000 --controllers U1,U2,exact --no-dwell-too --seed 1 \\
        --executor processes --workers 2 --out mc/
    swdelay summarize mc/
"""

from __future__ import annotations

import argparse
import sys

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
    _common(sweep)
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
    _common(mc)
    mc.set_defaults(func=cmd_montecarlo)

    summ = subparsers.add_parser(
        "summarize", help="statistics, paired comparisons and figures of a batch directory")
    summ.add_argument("dir", help="batch directory (with records/ and runs.parquet)")
    summ.set_defaults(func=cmd_summarize)


def _common(parser: argparse.ArgumentParser) -> None:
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
    parser.add_argument("--rerun-failed", action="store_true",
                        help="run again the runs recorded as worker_died or timeout")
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
        values = parse_grid_values(text, lambda v, k=key: typed_override(k, v))
        if _kind(key) == "number":
            values = [float(v) for v in values]
        grid[key] = values
    return grid


def _run(specs, args) -> int:
    from orchestrator.batch import run_batch

    report = run_batch(specs, executor=args.executor, workers=args.workers,
                       scheduler=args.scheduler, out_dir=args.out, retries=args.retries,
                       timeout=args.timeout, progress=not args.no_progress,
                       rerun=("worker_died", "timeout") if args.rerun_failed else ())
    print(report.line())
    return 0


def _guarded(command):
    def wrapper(args) -> int:
        try:
            return command(args)
        except ConfigurationError as exc:
            print(f"swdelay {args.command}: {exc}", file=sys.stderr)
            return 2
    wrapper.__doc__ = command.__doc__
    return wrapper


@_guarded
def cmd_sweep(args) -> int:
    """Run a parameter grid."""
    from orchestrator.batch import sweep_specs

    if not args.grid:
        raise ConfigurationError("--grid: give at least one KEY=VALUES")
    specs = sweep_specs(args.scenario, parse_grid(args.grid),
                        overrides=parse_overrides(args.overrides))
    return _run(specs, args)


@_guarded
def cmd_montecarlo(args) -> int:
    """Run a Monte Carlo over random switching signals."""
    from orchestrator.batch import montecarlo_specs

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    specs = montecarlo_specs(args.scenario, args.n, controllers=controllers, seed=args.seed,
                             no_dwell_too=args.no_dwell_too,
                             overrides=parse_overrides(args.overrides))
    return _run(specs, args)


@_guarded
def cmd_summarize(args) -> int:
    """Write summary.md and figures into a batch directory and print the table."""
    from orchestrator.analysis import summarize

    summary = summarize(args.dir)
    print(summary.markdown)
    print(f"written: {', '.join(str(p) for p in summary.files)}")
    return 0
