"""``swdelay build-fmu``, ``swdelay validate`` and ``swdelay cache``: the plant FMU."""

from __future__ import annotations

import argparse
import sys

from swdelay.errors import ConfigurationError, FMUError


def _spec(source: str):
    """The PlantSpec of the ``[plant]`` table of a TOML file or a shipped scenario (``paper``)."""
    from fmus import PlantSpec
    from orchestrator.scenario import resolve_source

    return PlantSpec.from_toml(resolve_source(source))


def _build(args: argparse.Namespace) -> int:
    from fmus import build_plant_fmu

    try:
        spec = _spec(args.spec) if args.spec else None
        given = (args.states, args.inputs, args.modes)
        if spec is None and None in given:
            raise ConfigurationError("give --states, --inputs and --modes, or --spec")
        dims = given
        if spec is not None:             # sizes given next to --spec must match it
            own = (spec.n_states, spec.n_inputs, spec.n_modes)
            dims = tuple(s if g is None else g for g, s in zip(given, own))
        path = build_plant_fmu(*dims, out=args.output, spec=spec, force=args.force,
                               fmi_version=args.fmi_version)
    except ConfigurationError as exc:
        print(f"swdelay build-fmu: {'; '.join(exc.problems)}", file=sys.stderr)
        return 2
    except FMUError as exc:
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


def _cache(args: argparse.Namespace) -> int:
    from fmus.build import cache_dir, cached_fmus, clear_cache

    if args.action == "clear":
        print(f"{cache_dir()}: removed {clear_cache()} FMU(s)")
    else:
        for path in cached_fmus():
            print(path)
    return 0


def register(subparsers) -> None:
    """Add the ``build-fmu``, ``validate`` and ``cache`` sub-commands."""
    build = subparsers.add_parser(
        "build-fmu", help="build the plant FMU (FMI 2.0 or 3.0 Co-Simulation, C99)",
        description="Build the switched linear plant with a delayed input as an FMI 2.0 "
        "(or, with --fmi-version 3, FMI 3.0) Co-Simulation FMU with n states, m inputs and "
        "p modes. Every plant value is a "
        "parameter; --spec bakes a scenario's values in as start values.")
    build.add_argument("--states", "-n", type=int, metavar="N",
                       help="number of states n (default: from --spec)")
    build.add_argument("--inputs", "-m", type=int, metavar="M",
                       help="number of inputs m (default: from --spec)")
    build.add_argument("--modes", "-p", type=int, metavar="P",
                       help="number of modes p (default: from --spec)")
    build.add_argument("--spec", metavar="SCENARIO",
                       help="bake in the start values of a scenario's plant (a TOML file or "
                       "a shipped name such as 'paper')")
    build.add_argument("-o", "--output", required=True, metavar="PLANT.fmu",
                       help="where to write the .fmu (a directory gets "
                       "<modelIdentifier>.fmu)")
    build.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                       help="FMI 2.0 (default) or FMI 3.0 Co-Simulation, from the same model")
    build.add_argument("--force", action="store_true",
                       help="overwrite an existing file that swdelay did not write")
    build.set_defaults(func=_build)

    validate = subparsers.add_parser(
        "validate", help="validate a plant FMU (fmpy validation + the plant's contract)",
        description="Run fmpy's validation and the plant FMU's own checks (variables, flags, "
        "exactness against scipy.linalg.expm, timing contract). Exit code 1 on any problem.")
    validate.add_argument("fmu", metavar="PLANT.fmu", help="the FMU to check")
    validate.set_defaults(func=_validate)

    cache = subparsers.add_parser(
        "cache", help="list or clear the FMU cache ($SWDELAY_CACHE or ~/.cache/swdelay)",
        description="The FMU cache holds one FMU per plant size and source version "
        "(plus FMUs built with --spec). 'list' prints them, 'clear' deletes them.")
    cache.add_argument("action", choices=("list", "clear"))
    cache.set_defaults(func=_cache)
