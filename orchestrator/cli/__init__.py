"""The ``swdelay`` command line: one sub-module per command group.

Each module in :data:`COMMAND_MODULES` defines ``register(subparsers)``, which adds its
sub-commands and sets ``func`` on each parser; ``func(args)`` returns the exit code.
"""

from __future__ import annotations

import argparse
import logging
import sys

from orchestrator.cli import batch, fmu, reproduce, simulate, stability
from swdelay import __version__

COMMAND_MODULES = (fmu, simulate, batch, reproduce, stability)


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every registered sub-command."""
    parser = argparse.ArgumentParser(
        prog="swdelay",
        description="Switched linear systems with a long input delay: FMU co-simulation, "
        "average (U1) and averaging (U2) predictor feedback, batch studies.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    parser.add_argument("--version", action="version", version=f"swdelay {__version__}",
                        help="print the installed swdelay version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``swdelay`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:  # commands that hold resources catch it earlier and clean up
        print(f"swdelay {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
