"""``swdelay stability SCENARIO --out DIR [--h H]``: the exact stability analysis."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from swdelay.errors import ConfigurationError, DimensionError


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive finite number")
    return value


def register(subparsers) -> None:
    """Add the ``stability`` command."""
    p = subparsers.add_parser(
        "stability", help="exact stability of the sampled loop: frozen modes, periodic "
                          "switching, minimum dwell time",
        description="Build the lifted closed loop (exact ZOH) of U1, U2 and the exact "
                    "predictor for SCENARIO, and write stability.json, stability.md and "
                    "figures/ into DIR. Exit 0 on success, 2 on bad input.")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--h", default=1e-3,
                   help="step of the frozen-mode analysis (default 1e-3)")
    p.add_argument("--margin-h", default=None,
                   help="step of the delay-margin bisection (default max(h, 5e-3))")
    p.add_argument("--map-h", default=0.02,
                   help="step of the periodic map (default 0.02)")
    p.add_argument("--fine-h", default=0.01,
                   help="step of the map's convergence check (default 0.01)")
    p.add_argument("--no-crosscheck", action="store_true",
                   help="skip the FMU co-simulation cross-checks")
    p.add_argument("--force", action="store_true", help="overwrite existing results in DIR")
    p.set_defaults(func=run_stability)


def run_stability(args: argparse.Namespace) -> int:
    """Run the analysis and write its files; return the exit code."""
    from orchestrator.scenario import Scenario
    from orchestrator.stability import analysis, report

    out: Path = args.out
    steps = {}
    for name in ("h", "margin_h", "map_h", "fine_h"):
        value = getattr(args, name)
        if value is None:
            continue
        try:
            steps[name] = _positive(str(value))
        except argparse.ArgumentTypeError as exc:
            print(f"error: --{name.replace('_', '-')}: {exc}", file=sys.stderr)
            return 2
    if out.exists() and not out.is_dir():
        print(f"error: --out {out}: exists and is not a directory", file=sys.stderr)
        return 2
    existing = [name for name in report.OUTPUTS if (out / name).exists()]
    if existing and not args.force:
        print(f"error: --out {out}: {existing[0]} exists; use --force to overwrite",
              file=sys.stderr)
        return 2
    margin_h = steps.get("margin_h", max(steps["h"], 5e-3))
    try:
        scenario = Scenario.load(args.scenario)
        settings = analysis.Settings(h=steps["h"], margin_h=margin_h, map_h=steps["map_h"],
                                     fine_h=steps["fine_h"],
                                     crosscheck=not args.no_crosscheck)
        settings.check(scenario)
    except (ConfigurationError, DimensionError) as exc:
        msgs = getattr(exc, "problems", None) or [str(exc)]
        print(f"error: {args.scenario}: " + "; ".join(msgs), file=sys.stderr)
        return 2
    try:
        (out / "figures").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"error: --out {out}: {exc.strerror}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    try:
        result, _ = analysis.analyse(scenario, settings,
                                     progress=lambda msg: print(msg, file=sys.stderr))
    except (ConfigurationError, DimensionError) as exc:
        msgs = getattr(exc, "problems", None) or [str(exc)]
        print(f"error: {args.scenario}: " + "; ".join(msgs), file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    report.write_json(result, out / "stability.json")
    report.map_figure(result, out / "figures" / "stability_map.png",
                      box=(scenario.signal_config.tau_d or 0.0,
                           scenario.signal_config.tau_bar_d or 0.0))
    report.margins_figure(result, out / "figures" / "frozen_margins.png")
    (out / "stability.md").write_text(report.markdown(result, elapsed))
    print(report.reproduce_section(result))
    tm = result["timing"]
    print(f"wrote {out}/stability.json, stability.md, figures/ (2 figures) in {elapsed:.1f} s "
          f"(frozen {tm['frozen_s']:.1f} s at h = {settings.h:g}, margins at h = "
          f"{settings.margin_h:g}; periodic {tm['periodic_s']:.1f} s: map at h = "
          f"{settings.map_h:g}, check at h = {settings.fine_h:g})")
    return 0
