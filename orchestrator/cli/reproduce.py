"""``swdelay reproduce --out DIR [--fast]``: the paper's Section 4 end to end."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``reproduce`` sub-command to ``subparsers``."""
    parser = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's Section 4: Table 1, figures, theorem constants, "
             "delay-mismatch margins and a report",
        description="Run the paper's example (the shipped 'paper' scenario) in the published "
                    "and the exact discretisation and write table1.csv, theory.json, "
                    "mismatch.csv, mismatch_margin.csv, figures/*.png|svg, report.md and "
                    "report.html into DIR.",
        epilog="A file in DIR that reproduce did not write (e.g. your own report.md) is never "
               "replaced: the command refuses before any work. Finished runs are kept in "
               "DIR/.swdelay-runs and reused by a rerun into the same DIR. Exit status: 0 "
               "done, 2 configuration or output-folder error, 130 interrupted (Ctrl-C).")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="output folder (created if missing)")
    parser.add_argument("--fast", action="store_true",
                        help="Table 1 with two exact steps and J at D/D_c = 0.95, 1, 1.05; "
                             "no stability margins (a short horizon cannot decide them); "
                             "about 20-60 s on 2 cores")
    parser.add_argument("--no-resume", action="store_true",
                        help="simulate every run again instead of reusing the runs finished "
                             "by an earlier call into the same DIR")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="worker processes (default 2)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the reproduction and print its summary; return the exit code."""
    from dataclasses import replace

    from orchestrator.reproduce import FAST, FULL, reproduce, summary_lines
    from swdelay.errors import ConfigurationError, FMUError

    plan = FAST if args.fast else FULL
    if args.workers is not None:
        if args.workers < 1:
            print(f"swdelay reproduce: --workers {args.workers}: expected >= 1",
                  file=sys.stderr)
            return 2
        plan = replace(plan, workers=args.workers)
    try:
        repro = reproduce(args.out, plan, progress=not args.no_progress,
                          resume=not args.no_resume)
    except KeyboardInterrupt:
        print("swdelay reproduce: interrupted (finished runs are kept for a rerun)",
              file=sys.stderr)
        return 130
    except ConfigurationError as exc:
        print(f"swdelay reproduce: {'; '.join(exc.problems)}", file=sys.stderr)
        return 2
    except FMUError as exc:
        print(f"swdelay reproduce: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"swdelay reproduce: {exc.strerror or exc} ({exc.filename or args.out})",
              file=sys.stderr)
        return 2
    print("\n".join(summary_lines(repro)))
    return 0
