"""``swdelay build-controller-fmu`` and ``swdelay export-ssp``: the loop for FMI tools."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swdelay.errors import ConfigurationError, DimensionError, FMUError

LAWS = ("U1", "U2", "exact", "state-feedback", "single-mode")


def _scenario(args: argparse.Namespace):
    from orchestrator.scenario import Scenario

    overrides = list(args.overrides)
    if args.controller:
        overrides.append(f"controller.type={args.controller}")
    if args.no_dwell:
        overrides.append("controller.use_dwell_time=false")
    return Scenario.load(args.scenario, overrides)


def _fail(command: str, exc: Exception) -> int:
    problems = exc.problems if isinstance(exc, ConfigurationError) else [str(exc)]
    for problem in problems:
        print(f"swdelay {command}: {problem}", file=sys.stderr)
    return 1 if isinstance(exc, FMUError) else 2


def _build_controller(args: argparse.Namespace) -> int:
    from fmus.controller.fmu import build_controller_fmu

    try:
        scenario = _scenario(args)
        law = scenario.controller()
        if law.describe().get("name") not in LAWS:
            raise ConfigurationError(f"controller {law.describe().get('name')!r}: only the "
                                     f"built-in laws ({', '.join(LAWS)}) exist as FMUs")
        path = build_controller_fmu(law.describe(), args.output,
                                    u_history=scenario.plant_spec().u_history,
                                    force=args.force, fmi_version=args.fmi_version)
    except (ConfigurationError, DimensionError, FMUError) as exc:
        return _fail("build-controller-fmu", exc)
    print(path)
    return 0


def _export(args: argparse.Namespace) -> int:
    from orchestrator.ssp import export_ssp, validate_ssd

    try:
        scenario = _scenario(args)
        path = export_ssp(scenario, args.output, force=args.force)
        validate_ssd(path)
    except (ConfigurationError, DimensionError, FMUError) as exc:
        return _fail("export-ssp", exc)
    print(path)
    return 0


def _common(parser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO",
                        help="a scenario TOML file or a shipped name such as 'paper'")
    parser.add_argument("--controller", choices=LAWS, help="override controller.type")
    parser.add_argument("--no-dwell", action="store_true",
                        help="controller.use_dwell_time = false")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override any scenario key; repeatable")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")


def register(subparsers) -> None:
    """Add the ``build-controller-fmu`` and ``export-ssp`` sub-commands."""
    ctrl = subparsers.add_parser(
        "build-controller-fmu", help="build a scenario's controller as an FMI 2.0 FMU",
        description="Build the scenario's controller (U1, U2, the exact predictor, state "
        "feedback or the single-mode predictor) as a C FMI 2.0 Co-Simulation FMU: inputs "
        "x[i], sigma; outputs u[j], tau, P[i]; every value a parameter whose start value is "
        "the scenario's. Sampled every h (see the FMU's documentation/readme.md).")
    _common(ctrl)
    ctrl.add_argument("-o", "--output", required=True, type=Path, metavar="CTRL.fmu")
    ctrl.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                      help="FMI 2.0 (default) or FMI 3.0 Co-Simulation, from the same model")
    ctrl.set_defaults(func=_build_controller)

    ssp = subparsers.add_parser(
        "export-ssp", help="export the closed loop as an SSP 1.0 package (loop.ssp)",
        description="Write plant, controller and signal-source FMUs, their connections, "
        "parameter values and the default experiment as an SSP 1.0 archive for a fixed-step "
        "Jacobi master such as libcosim (the plant's delay is exported as D - h to "
        "compensate the master's one step of latency; docs/fmi-toolchains.md).")
    _common(ssp)
    ssp.add_argument("-o", "--output", required=True, type=Path, metavar="LOOP.ssp")
    ssp.set_defaults(func=_export)
