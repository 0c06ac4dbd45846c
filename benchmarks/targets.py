"""Issue 7's targets, judged on the measurements of one run, as table rows."""

from __future__ import annotations

from benchmarks.measure import CONTROLLERS, Results
from benchmarks.systems import Case
from benchmarks.table import Row, status, times, us

#: The paper's sizes: n = 2, m = 1, p = 3, D/h = 1000 (D = 1, h = 1e-3).
PAPER = Case(2, 1, 3, 1000)
PAPER_STEPS = 10_000
STEP_TARGET_S = 5e-6           # issue 13: "about 5 us"; judged on the ratio, like the engine
SPEEDUP_TARGET = 20.0
P_RATIO_TARGET = 1.5
DOSTEP_TARGET_NS = 1000.0
BATCH_TARGET = 30.0            # issue 13: Python loop, 2 workers, summary storage
BATCH_COMPILED_TARGET = 200.0
COMPILED_STEP_TARGET_S = 0.3e-6
COMPILED_SPEEDUP_TARGET = 300.0
STARTUP_TARGET_S = 1.0
MEMORY_LIMIT = 12 * 2**30      # half of the 24 GiB machine


def _ratio(a, b):
    return a / b if a is not None and b else None


def measured_rows(results: Results) -> list[Row]:
    """One row per controller-alone and co-simulation measurement, naive alongside."""
    rows = []
    for (what, name, case), ours in results.ours.items():
        naive = results.naive.get((what, name, case))
        label = {"alone": f"{name} alone", "cosim": f"co-sim step {name}",
                 "literal": f"co-sim step {name} vs literal loop",
                 "compiled": f"compiled engine step {name}",
                 "python-core": f"co-sim step {name}, Python loop + C core"}[what]
        target, ok = "", None
        if what == "compiled" and case == PAPER:
            speed = _ratio(naive, ours)
            target = f"~{us(COMPILED_STEP_TARGET_S)}, >= {COMPILED_SPEEDUP_TARGET:g}x"
            ok = speed is not None and speed >= COMPILED_SPEEDUP_TARGET
        elif what == "cosim" and case == PAPER:
            speed = _ratio(naive, ours)
            target = f"~{us(STEP_TARGET_S)}, >= {SPEEDUP_TARGET:g}x"
            ok = speed is not None and speed >= SPEEDUP_TARGET
        rows.append(Row(label, case.label, us(ours), us(naive), times(_ratio(naive, ours)),
                        target, status(ok)))
    return rows


def _scaling_row(results, what, name, small: Case, large: Case, target: float,
                 label: str) -> Row | None:
    ours = _ratio(results.ours.get((what, name, large)), results.ours.get((what, name, small)))
    if ours is None:
        return None
    naive = _ratio(results.naive.get((what, name, large)),
                   results.naive.get((what, name, small)))
    return Row(label, f"{small.label} -> {large.label.split()[-1]}"
               if small.N != large.N else f"{small.label} -> p={large.p}",
               times(ours), times(naive), "", f"<= {target:g}x", status(ours <= target))


def scaling_rows(results: Results) -> list[Row]:
    """U2 cost p = 30 vs p = 3, and every cost D/h = 10^4 vs 10^3 (linear at most)."""
    rows = []
    for what in ("alone", "cosim"):
        for n in (2, 10):
            small = Case(n, 1, 3, 1000)
            large = Case(n, 1, 30, 1000)
            rows.append(_scaling_row(results, what, "U2", small, large, P_RATIO_TARGET,
                                     f"U2 {what}: cost p=30 / p=3"))
        for name in CONTROLLERS:
            for n in (2, 10):
                small, large = Case(n, 1, 3, 1000), Case(n, 1, 3, 10000)
                rows.append(_scaling_row(results, what, name, small, large, 10.0,
                                         f"{name} {what}: cost D/h x10"))
    return [r for r in rows if r is not None]


def dostep_rows(results: Results) -> list[Row]:
    """doStep alone from C, and the FMI calls of one co-simulation step from C, per D/h."""
    rows = []
    for N, timing in results.extra.get("dostep", {}).items():
        case = f"n=2 m=1 p=3 D/h={N}, h=1e-3 repeated"
        rows.append(Row("FMU doStep alone, from C", case, f"{timing.dostep_ns:.0f} ns", "", "",
                        f"<= {DOSTEP_TARGET_NS:.0f} ns",
                        status(timing.dostep_ns <= DOSTEP_TARGET_NS)))
        rows.append(Row("FMI calls of one step, from C", case, f"{timing.loop_ns:.0f} ns", "",
                        "", "", ""))
    return rows


def engine_rows(results: Results) -> list[Row]:
    """The compiled engine's scaling table (U2), the C limit and the CLI start-up."""
    rows = []
    for (name, case), step in results.extra.get("core", {}).items():
        rows.append(Row(f"C loop limit: {name} core step alone", case.label, us(step), "", "",
                        "", ""))
    for key, what in (("scaling", "compiled engine step U2, no P recorded"),
                      ("scaling-folded", "compiled engine step U2, folded form, no P recorded")):
        for case, (step, nbytes, *form) in results.extra.get(key, {}).items():
            # a difference of two runs can vanish in the noise: not a time, so not shown
            shown = us(step) if step and step > 0 else "n/a (noise)"
            sums = f"; {form[0]}" if form else ""
            rows.append(Row(what, case.label, f"{shown}; core {nbytes / 2**20:.3g} MiB{sums}",
                            "", "", "", ""))
    for args, seconds in results.extra.get("startup", {}).items():
        rows.append(Row(f"start-up: swdelay {args}", "fresh process", f"{seconds:.2f} s", "",
                        "", f"< {STARTUP_TARGET_S:g} s (quiet machine)",
                        status(seconds < STARTUP_TARGET_S)))
    return rows


def _steps(results: Results, key: str) -> dict:
    """{case: seconds per step} of one scaling table, without the steps lost in the noise."""
    return {case: step for case, (step, *_) in results.extra.get(key, {}).items()
            if step and step > 0}       # a difference of two runs can vanish in the noise


def _p_ratio_row(rows: list, what: str, table: dict, case: Case, step: float) -> None:
    """Append the row of ``table``'s cost at p = 30 over its cost at ``case`` (p = 3)."""
    wide = Case(case.n, case.m, 30, case.N)
    if case.p == 3 and wide in table:
        ratio = table[wide] / step
        rows.append(Row(what, f"{case.label} -> p=30", times(ratio), "", "",
                        f"<= {P_RATIO_TARGET:g}x", status(ratio <= P_RATIO_TARGET)))


def engine_scaling_rows(results: Results) -> list[Row]:
    """Ratios of the compiled engine's scaling table (U2, no P): p = 30 / p = 3 at each n and
    D/h, and D/h x10 at each n and p (linear in D/h: at most 10x); then the same p ratio in
    the folded form (every sum direct, ``benchmarks.engine.FOLDED``), whose cost does not
    depend on p, and the core's own choice against that form at the same case (at most
    the p-independent cost: the core takes running tails only where they are cheaper)."""
    table, folded = _steps(results, "scaling"), _steps(results, "scaling-folded")
    rows = []
    for case, step in sorted(table.items(), key=lambda kv: (kv[0].N, kv[0].n, kv[0].p)):
        _p_ratio_row(rows, "compiled U2: cost p=30 / p=3", table, case, step)
        longer = Case(case.n, case.m, case.p, case.N * 10)
        if longer in table:
            ratio = table[longer] / step
            rows.append(Row("compiled U2: cost D/h x10", f"{case.label} -> D/h={longer.N}",
                            times(ratio), "", "", "<= 10x", status(ratio <= 10.0)))
    for case, step in sorted(folded.items(), key=lambda kv: (kv[0].N, kv[0].n, kv[0].p)):
        _p_ratio_row(rows, "compiled U2, folded form: cost p=30 / p=3", folded, case, step)
        if case in table:
            ratio = table[case] / step
            rows.append(Row("compiled U2: core's choice / folded form", case.label,
                            times(ratio), "", "", f"<= {P_RATIO_TARGET:g}x",
                            status(ratio <= P_RATIO_TARGET)))
    return rows


def batch_rows(results: Results) -> list[Row]:
    """Monte Carlo runs/s on 1 and 2 workers vs the naive loop's runs/s (1 process)."""
    if "batch1" not in results.extra:
        return []
    naive_steps = [results.naive[k] for k in results.naive
                   if k[0] == "cosim" and k[2] == PAPER]
    naive_rate = len(naive_steps) / (sum(naive_steps) * PAPER_STEPS) if naive_steps else None
    naive_text = f"{naive_rate:.3g} runs/s" if naive_rate else ""
    rows = []
    for engine, target in (("", BATCH_TARGET), ("-compiled", BATCH_COMPILED_TARGET)):
        for workers in (1, 2):
            tp = results.extra.get(f"batch{workers}{engine}")
            if tp is None:
                continue
            what = (f"Monte Carlo paper T=10 h=1e-3, {workers} worker"
                    f"{'s' if workers > 1 else ''}{', compiled engine' if engine else ''}")
            rows.append(Row(f"{what}, batch", f"{tp.runs[1]} runs, start-up included",
                            f"{tp.batch:.3g} runs/s", naive_text,
                            times(_ratio(tp.batch, naive_rate)), "", ""))
            ok = tp.steady >= target if workers == 2 and tp.steady else None
            steady = f"{tp.steady:.3g} runs/s" if tp.steady else "n/a (noise)"
            rows.append(Row(f"{what}, steady", f"{tp.runs[1]} - {tp.runs[0]} runs", steady,
                            naive_text, times(_ratio(tp.steady, naive_rate)),
                            f">= {target:g} runs/s" if workers == 2 else "", status(ok)))
        cpu = results.extra.get(f"batch-cpu-{'compiled' if engine else 'python'}")
        if cpu:
            rate = 2 / cpu
            label = "compiled engine" if engine else "Python loop"
            rows.append(Row(f"Monte Carlo paper T=10, 2 workers, {label}, CPU per run",
                            "driver + workers, extra runs of the larger batch",
                            f"{cpu * 1e3:.3g} ms = {rate:.3g} runs/s on 2 idle cores",
                            naive_text, times(_ratio(rate, naive_rate)),
                            f">= {target:g} runs/s", status(rate >= target)))
    return rows


def memory_rows(results: Results) -> list[Row]:
    """The large cases: per-step cost and peak RSS of a fresh process per controller."""
    rows = []
    for key, report in results.extra.items():
        if not (isinstance(key, tuple) and key[0] == "memory"):
            continue
        _, name, case = key
        if "error" in report:
            rows.append(Row(f"{name} alone, in memory", case.label, report["error"], "", "",
                            "runs within memory", status(False)))
            continue
        peak = report["peak_rss_bytes"]
        rows.append(Row(f"{name} alone, in memory", case.label,
                        f"{us(report['step_s'])}; peak RSS {peak / 2**30:.2f} GiB", "", "",
                        f"peak RSS <= {MEMORY_LIMIT / 2**30:.0f} GiB",
                        status(peak <= MEMORY_LIMIT)))
    return rows


def rows(results: Results) -> list[Row]:
    """Every row of the table, measured ones first, then the target checks."""
    return (measured_rows(results) + dostep_rows(results) + engine_rows(results)
            + engine_scaling_rows(results) + batch_rows(results)
            + scaling_rows(results) + memory_rows(results))


def header_notes() -> list[str]:
    """Lines printed under the table: how to read it."""
    return [
        "naive = the published algorithm with every sum recomputed at every step "
        "(benchmarks/naive.py); naive/ours = speed-up, same case, same run.",
        "Times per step: median over repeats of the mean over many steps, after warm-up; "
        "co-sim = (run of K2 steps - run of K1 steps) / (K2 - K1), FMU + controller + "
        "recording.",
        "literal = the scripts' own loop, one matrix_power per term of every sum "
        "(benchmarks.naive.literal_power_sum), for scale.",
        "Cases: random modes from a fixed seed (benchmarks/systems.py), LQR gains, "
        "dwell 0.9-2.5 s, h = 1e-3; m = max(1, n // 10). BLAS on one thread.",
    ]
