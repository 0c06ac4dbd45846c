"""``swdelay simulate`` and ``swdelay scenario check|list``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from orchestrator.scenario import Scenario, check, shipped_names
from swdelay.errors import ConfigurationError, FMUError


def register(subparsers) -> None:
    """Add the ``simulate`` and ``scenario`` commands to the top-level parser."""
    sim = subparsers.add_parser(
        "simulate", help="run one scenario in closed loop through the plant FMU",
        description="Run SCENARIO (a TOML path or a shipped name such as 'paper') and "
                    "print J (141), the status and a one-line summary. Exit 0 when the run "
                    "reached T, 1 when it failed (diverged, fmu_error, timeout), 2 for a "
                    "configuration error.")
    sim.add_argument("scenario", metavar="SCENARIO")
    sim.add_argument("--controller", metavar="NAME",
                     help="override controller.type: U1, U2, exact, state-feedback, "
                          "single-mode or a law registered under the entry-point group "
                          "swdelay.controllers")
    sim.add_argument("--no-dwell", action="store_true",
                     help="controller.use_dwell_time = false")
    sim.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY=VALUE",
                     help="override any scenario key, typed by the schema "
                          "(e.g. --set simulation.integrator=euler); repeatable")
    sim.add_argument("--out", type=Path, metavar="FILE",
                     help="write the result: .parquet (attrs kept) or .csv (FMI layout)")
    sim.add_argument("--plot", type=Path, metavar="PNG", help="save a figure of the run")
    sim.set_defaults(func=run_simulate)

    scen = subparsers.add_parser("scenario", help="check or list scenario files")
    sub = scen.add_subparsers(dest="scenario_command", metavar="ACTION")
    chk = sub.add_parser("check", help="list every problem of a scenario file",
                         description="Validate FILE as a whole; exit 1 if it has problems.")
    chk.add_argument("file", metavar="FILE")
    chk.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY=VALUE", help="check with overrides applied")
    chk.set_defaults(func=run_check)
    lst = sub.add_parser("list", help="list the shipped scenarios")
    lst.set_defaults(func=run_list)


def run_simulate(args: argparse.Namespace) -> int:
    """Load, override, simulate, print J and the status; return the exit code."""
    from orchestrator.simulate import simulate

    overrides = list(args.overrides)
    if args.controller:
        overrides.append(f"controller.type={args.controller}")
    if args.no_dwell:
        overrides.append("controller.use_dwell_time=false")
    try:
        scenario = Scenario.load(args.scenario, overrides)
        result = simulate(scenario)
    except ConfigurationError as exc:
        _print_problems(args.scenario, exc.problems)
        return 2
    except FMUError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    _report(scenario, result)
    _write(result, args.out, args.plot)
    return 0 if result.ok else 1


def _report(scenario: Scenario, result) -> None:
    c = scenario.controller_config
    from controllers.registry import uses_dwell_time

    label = c.type + ("" if c.use_dwell_time or not uses_dwell_time(c.type) else " (no dwell)")
    if result.ok and "plant" in result.attrs:
        print(f"J = {result.cost():.6g} (exact), {result.cost('trapezoid'):.6g} (trapezoid)")
    else:
        print(f"J = nan (run did not reach T = {scenario.simulation.T:g})")
    print(f"status: {result.status}" + (f" - {result.message}" if result.message else ""))
    wall = result.attrs.get("wall_time_s", float("nan"))
    print(f"{label} on {scenario.name or 'scenario'}: {len(result.df)} rows, h = "
          f"{scenario.simulation.h:g}, T = {scenario.simulation.T:g}, D = {scenario.plant.D:g}, "
          f"{scenario.simulation.integrator}/{c.discretization}, wall {wall:.3f} s")


def _write(result, out: Path | None, plot: Path | None) -> None:
    if out is not None:
        if out.suffix.lower() == ".csv":
            result.to_csv(out)
        else:
            result.to_parquet(out)
        print(f"wrote {out}")
    if plot is not None:
        result.plot().savefig(plot, dpi=120)
        print(f"wrote {plot}")


def _print_problems(source: str, problems: list[str]) -> None:
    print(f"{source}: {len(problems)} problem(s)", file=sys.stderr)
    for msg in problems:
        print(f"  {msg}", file=sys.stderr)


def run_check(args: argparse.Namespace) -> int:
    """Print every problem of FILE (exit 1) or 'ok' (exit 0)."""
    try:
        problems = check(args.file, args.overrides or None)
    except ConfigurationError as exc:
        problems = list(exc.problems)
    if problems:
        print(f"{args.file}: {len(problems)} problem(s)")
        for msg in problems:
            print(f"  {msg}")
        return 1
    print(f"{args.file}: ok")
    return 0


def run_list(args: argparse.Namespace) -> int:
    """Print the names of the shipped scenarios."""
    for name in shipped_names():
        print(name)
    return 0
