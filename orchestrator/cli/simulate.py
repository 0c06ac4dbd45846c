"""``swdelay simulate`` and ``swdelay scenario check|list|show``.

Exit codes of ``simulate`` (the same for every run, and in its ``--help``):
0 the run reached T and the stability verdict is ``stable``; 1 the run failed (diverged,
fmu_error, timeout) or its verdict is ``unstable`` (or ``none``: a horizon of a few steps
has no decay ratio); 2 a configuration or environment error
(bad scenario, unusable output path, a horizon too large for memory); 130 interrupted
(Ctrl-C). The printed ``verdict:`` line says the same for a script that reads the output.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from orchestrator.scenario import Scenario, check, shipped_names
from swdelay.constants import ENGINES
from swdelay.errors import ConfigurationError, DimensionError, FMUError

#: Result formats of ``simulate --out``, by extension.
OUT_SUFFIXES = (".parquet", ".csv")
#: Figure formats of ``simulate --plot``, by extension.
PLOT_SUFFIXES = (".png", ".svg", ".pdf")
#: Exit code after Ctrl-C (128 + SIGINT), as shells report it.
RC_INTERRUPTED = 130

_SIMULATE_EPILOG = """\
output: J (141) by the exact and the trapezoid rule, the status (did the run reach T),
a verdict line, e.g.
  verdict: stable (decay ratio 0.0123 < 0.5); |x(T)| = 1.2e-05, max |x| = 1.42
and a one-line summary. The verdict is orchestrator.results.is_stable: max |x| over
[3T/4, T] below 0.5 times max |x| over [T/4, T/2] (a finite-horizon test: choose T long
enough for the loop's decay to show).

exit status: 0 reached T and stable; 1 failed run (diverged, fmu_error, timeout) or
verdict unstable (or none: T of a few steps); 2 configuration or output-path error
(nothing is simulated); 130 interrupted (Ctrl-C); 141 the reader of stdout went away."""


def register(subparsers) -> None:
    """Add the ``simulate`` and ``scenario`` commands to the top-level parser."""
    sim = subparsers.add_parser(
        "simulate", help="run one scenario in closed loop through the plant FMU",
        description="Run SCENARIO (a TOML path or a shipped name such as 'paper') and "
                    "print J (141), the status, the stability verdict and a summary.",
        epilog=_SIMULATE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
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
    sim.add_argument("--controller-fmu", action="store_true",
                     help="step the controller as its C FMU (build-controller-fmu) instead "
                          "of the Python object")
    sim.add_argument("--engine", choices=ENGINES, default="python",
                     help="the loop: python (the reference, any controller; default) or "
                          "compiled (the whole run in one C call with the controller's C "
                          "twin; swdelay's predictor controllers)")
    sim.add_argument("--out", type=Path, metavar="FILE",
                     help="write the result: FILE.parquet (metadata in df.attrs) or FILE.csv "
                          "(FMI layout); an existing file is kept unless --force")
    sim.add_argument("--plot", type=Path, metavar="FIG",
                     help="save a figure of the run (.png, .svg or .pdf)")
    sim.add_argument("--force", action="store_true",
                     help="replace existing --out / --plot files")
    sim.add_argument("-q", "--quiet", action="store_true",
                     help="no progress bar (it is shown on a terminal for runs over 2 s)")
    sim.set_defaults(func=run_simulate)

    scen = subparsers.add_parser("scenario", help="check, list or export scenario files")
    sub = scen.add_subparsers(dest="scenario_command", metavar="ACTION")
    chk = sub.add_parser("check", help="list every problem of a scenario file",
                         description="Validate FILE as a whole, including the controller "
                                     "design simulate would do (controllability, pole "
                                     "placement, averaging); exit 1 if it has problems.")
    chk.add_argument("file", metavar="FILE")
    chk.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY=VALUE", help="check with overrides applied")
    chk.set_defaults(func=run_check)
    lst = sub.add_parser("list", help="list the shipped scenarios with their descriptions")
    lst.set_defaults(func=run_list)
    show = sub.add_parser(
        "show", help="print a standalone copy of a scenario (signal inlined)",
        description="Print SCENARIO as TOML with its switching signal written inline, so "
                    "that 'swdelay scenario show paper > my.toml' loads from any folder.")
    show.add_argument("scenario", metavar="SCENARIO")
    show.set_defaults(func=run_show)


def _error(command: str, message: str) -> None:
    print(f"swdelay {command}: {message}", file=sys.stderr)


def _check_outputs(args: argparse.Namespace) -> None:
    from orchestrator.outputs import check_output_file

    if args.out is not None:
        check_output_file(args.out, OUT_SUFFIXES, force=args.force, what="--out")
    if args.plot is not None:
        check_output_file(args.plot, PLOT_SUFFIXES, force=args.force, what="--plot")
    if args.out is not None and args.plot is not None and \
            args.out.resolve() == args.plot.resolve():
        raise ConfigurationError(f"--out and --plot name the same file {str(args.out)!r}")


def run_simulate(args: argparse.Namespace) -> int:
    """Load, check the outputs, simulate, print J, status and verdict; return the exit code."""
    try:
        return _simulate(args)
    except KeyboardInterrupt:
        _error("simulate", "interrupted")
        return RC_INTERRUPTED


def _simulate(args: argparse.Namespace) -> int:
    from orchestrator.simulate import check_memory, simulate

    overrides = list(args.overrides)
    if args.controller:
        overrides.append(f"controller.type={args.controller}")
    if args.no_dwell:
        overrides.append("controller.use_dwell_time=false")
    try:
        scenario = Scenario.load(args.scenario, overrides)
    except ConfigurationError as exc:
        _print_problems(args.scenario, exc.problems)
        return 2
    try:
        _check_outputs(args)
        check_memory(scenario)
        progress = not args.quiet and sys.stderr.isatty()
        result = simulate(scenario, progress=progress, engine=args.engine,
                          controller_fmu=args.controller_fmu)
    except (ConfigurationError, DimensionError) as exc:
        _error("simulate", "; ".join(getattr(exc, "problems", None) or [str(exc)]))
        return 2
    except FMUError as exc:
        _error("simulate", str(exc))
        return 1
    try:        # the files first: a reader of stdout that goes away cannot lose them
        written = _write(result, args.out, args.plot)
    except OSError as exc:
        _error("simulate", f"writing the result failed: {exc.strerror or exc} "
                           f"({exc.filename or args.out})")
        return 2
    verdict = _report(scenario, result)
    for path in written:
        print(f"wrote {path}")
    return 0 if result.ok and verdict["stable"] else 1


def _report(scenario: Scenario, result) -> dict:
    c = scenario.controller_config
    from controllers.registry import uses_dwell_time

    label = c.type + ("" if c.use_dwell_time or not uses_dwell_time(c.type) else " (no dwell)")
    if result.ok and "plant" in result.attrs:
        print(f"J = {result.cost():.6g} (exact), {result.cost('trapezoid'):.6g} (trapezoid)")
    else:
        print(f"J = nan (run did not reach T = {scenario.simulation.T:g})")
    print(f"status: {result.status}" + (f" - {result.message}" if result.message else ""))
    verdict = result.stability()
    print(_verdict_line(verdict, result.ok))
    wall = result.attrs.get("wall_time_s", float("nan"))
    print(f"{label} on {scenario.name or 'scenario'}: {len(result.df)} rows, h = "
          f"{scenario.simulation.h:g}, T = {scenario.simulation.T:g}, D = {scenario.plant.D:g}, "
          f"{scenario.simulation.integrator}/{c.discretization}, wall {wall:.3f} s")
    return verdict


def _verdict_line(v: dict, reached: bool) -> str:
    norms = f"|x(T)| = {v['x_T_norm']:.3g}, max |x| = {v['max_x_norm']:.3g}"
    if not reached:
        return f"verdict: unstable (the run did not reach T); {norms}"
    if math.isnan(v["decay_ratio"]):
        return (f"verdict: none (T = {v['T']:g} is too short for a decay ratio: no grid "
                f"point in [T/4, T/2] or [3T/4, T]); {norms}")
    word, rel = ("stable", "<") if v["stable"] else ("unstable", ">=")
    return (f"verdict: {word} (decay ratio {v['decay_ratio']:.3g} {rel} {v['threshold']:g}); "
            f"{norms}")


def _write(result, out: Path | None, plot: Path | None) -> list[Path]:
    """Write ``--out`` and ``--plot`` (those given); return their paths."""
    if out is not None:
        if out.suffix.lower() == ".csv":
            result.to_csv(out)
        else:
            result.to_parquet(out)
    if plot is not None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        fig = result.plot()
        FigureCanvasAgg(fig)
        fig.savefig(plot, dpi=120)
    return [p for p in (out, plot) if p is not None]


def _print_problems(source: str, problems: list[str], stream=None) -> None:
    stream = sys.stderr if stream is None else stream
    print(f"{source}: {len(problems)} problem(s)", file=stream)
    for msg in problems:
        print(f"  {msg}", file=stream)


def design_problems(scenario: Scenario) -> list[str]:
    """Problems of the design ``simulate`` would do: the plant FMU spec, the gains (pole
    placement / LQR, controllability), the averages and the controller itself, built
    through the scenario's public API."""
    import numpy as np

    problems: list[str] = []
    for what, build in (("plant", scenario.plant_spec),
                        ("controller", lambda: scenario.controller(signal=scenario.signal()))):
        try:
            build()
        except (ConfigurationError, DimensionError) as exc:
            problems += list(getattr(exc, "problems", None) or [str(exc)])
        except (ValueError, np.linalg.LinAlgError, ArithmeticError) as exc:
            problems.append(f"{what}: {exc}")
    return problems


def run_check(args: argparse.Namespace) -> int:
    """Print every problem of FILE (exit 1) or 'ok' (exit 0)."""
    try:
        problems = check(args.file, args.overrides or None)
        if not problems:
            problems = design_problems(Scenario.load(args.file, args.overrides or None))
    except ConfigurationError as exc:
        problems = list(exc.problems)
    if problems:
        _print_problems(args.file, problems, sys.stdout)
        return 1
    print(f"{args.file}: ok")
    return 0


def run_list(args: argparse.Namespace) -> int:
    """Print the shipped scenarios, one per line: name and description."""
    names = shipped_names()
    width = max((len(n) for n in names), default=0)
    for name in names:
        try:
            description = Scenario.load(name).description
        except ConfigurationError as exc:
            description = f"(invalid: {exc.problems[0]})"
        print(f"{name:<{width}}  {description}".rstrip())
    return 0


def standalone_toml(scenario: Scenario) -> str:
    """The scenario as TOML that loads from any folder: a file signal is written inline.

    A random signal (``signal.random``) stays a seed: it is drawn the same anywhere.
    """
    import tomli_w

    raw = scenario.to_dict()
    if scenario.signal_config.file is not None:
        sig = scenario.signal()
        signal = {k: v for k, v in raw["signal"].items() if k != "file"}
        raw["signal"] = {"instants": [float(t) for t in sig.instants],
                         "modes": [int(m) for m in sig.modes], **signal}
    header = (f"# Standalone copy of scenario {scenario.name!r} written by "
              "'swdelay scenario show'; the switching signal is inline.\n")
    return header + tomli_w.dumps(raw)


def run_show(args: argparse.Namespace) -> int:
    """Print a standalone TOML copy of a scenario."""
    try:
        scenario = Scenario.load(args.scenario)
        text = standalone_toml(scenario)
    except ConfigurationError as exc:
        _print_problems(args.scenario, exc.problems)
        return 2
    except (TypeError, ValueError) as exc:
        _error("scenario show", f"{args.scenario}: cannot be written as TOML ({exc})")
        return 2
    sys.stdout.write(text)
    return 0
