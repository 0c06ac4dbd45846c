"""``swdelay build-fmu`` and ``swdelay validate``: build and check the plant FMU."""

from __future__ import annotations

import argparse
import sys

from swdelay.errors import ConfigurationError, FMUError


def _build(args: argparse.Namespace) -> int:
    from fmus import PlantSpec, build_plant_fmu

    try:
        spec = PlantSpec.from_toml(args.spec) if args.spec else None
        path = build_plant_fmu(args.states, args.inputs, args.modes, out=args.output, spec=spec)
    except (ConfigurationError, FMUError) as exc:
        print(f"swdelay build-fmu: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0


def _validate(args: argparse.Namespace) -> int:
    from fmus import validate_plant_fmu

    problems = validate_plant_fmu(args.fmu)
    for problem in problems:
        print(f"{args.fmu}: {problem}", file=sys.stderr)
    if problems:
        print(f"{args.fmu}: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print(f"{args.fmu}: OK")
    return 0


def register(subparsers) -> None:
    """Add the ``build-fmu`` and ``validate`` sub-commands."""
    build = subparsers.add_parser(
        "build-fmu", help="build the plant FMU (FMI 2.0 Co-Simulation, C99)",
        description="Build the switched linear plant with a delayed input as an FMI 2.0 "
        "Co-Simulation FMU with n states, m inputs and p modes.")
    build.add_argument("--states", "-n", type=int, required=True, metavar="N",
                       help="number of states n")
    build.add_argument("--inputs", "-m", type=int, required=True, metavar="M",
                       help="number of inputs m")
    build.add_argument("--modes", "-p", type=int, required=True, metavar="P",
                       help="number of modes p")
    build.add_argument("--spec", metavar="SCENARIO.toml",
                       help="take the start values from the [plant] table of a scenario")
    build.add_argument("-o", "--output", required=True, metavar="PLANT.fmu",
                       help="where to write the .fmu")
    build.set_defaults(func=_build)

    validate = subparsers.add_parser(
        "validate", help="validate a plant FMU (fmpy validation + the plant's contract)",
        description="Run fmpy's validation and the plant FMU's own checks (variables, flags, "
        "exactness against scipy.linalg.expm, timing contract). Exit code 1 on any problem.")
    validate.add_argument("fmu", metavar="PLANT.fmu", help="the FMU to check")
    validate.set_defaults(func=_validate)
