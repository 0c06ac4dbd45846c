"""The reproduction end to end: :func:`reproduce` runs the plan and writes every file."""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.figures import FORMATS
from orchestrator.outputs import OutputFolder
from orchestrator.reproduce.execution import RunCache, Runner, RunOutcome
from orchestrator.reproduce.margins import horizon_check, margin_table, search_margins
from orchestrator.reproduce.plan import (
    FULL,
    MISMATCH_CONTROLLERS,
    PaperRun,
    Plan,
    extended_signal,
    load_paper,
    mismatch_grid_specs,
    mismatch_spec,
    published_specs,
    table_specs,
)
from orchestrator.reproduce.plots import FIGURE_STEMS, write_figures
from orchestrator.reproduce.report import write_report
from orchestrator.reproduce.runner import PaperRunner
from orchestrator.reproduce.tables import (
    consistency,
    loop_gains,
    mismatch_table,
    table1,
    theory_constants,
)
from orchestrator.signals import SwitchingSignal
from swdelay.errors import ConfigurationError


@dataclass
class Reproduction:
    """Everything :func:`reproduce` computed (also what the report is written from).

    Attributes
    ----------
    out : pathlib.Path
    plan : Plan
    table : DataFrame
        ``table1.csv``.
    consistency : DataFrame
        See :func:`consistency`.
    theory : dict
        ``theory.json``.
    mismatch, margins : DataFrame
        ``mismatch.csv`` and ``mismatch_margin.csv``.
    searches : dict
        The finished :class:`MarginSearch` per (controller, history, side).
    outcomes : dict
        Every :class:`RunOutcome` of a run through the plant FMU by spec (``keep=False``).
    N_c : int
        D_c / h of the mismatch runs.
    figures : list of str
        Figure stems written under ``figures/``.
    loop_gains : dict
        :func:`loop_gains` of the scenario.
    check : DataFrame
        :func:`horizon_check`.
    timings : dict
        Wall-clock seconds per phase and in total.
    reused : int
        Runs through the plant FMU taken from the resume cache instead of simulated.
    simulated : int
        Runs through the plant FMU simulated by this call.
    stability : dict or None
        ``stability.json``: the exact analysis of :mod:`orchestrator.stability` (None in
        the ``--fast`` plan).
    """

    out: Path
    plan: Plan
    table: pd.DataFrame = None
    consistency: pd.DataFrame = None
    theory: dict = field(default_factory=dict)
    mismatch: pd.DataFrame = None
    margins: pd.DataFrame = None
    searches: dict = field(default_factory=dict)
    outcomes: dict = field(default_factory=dict)
    N_c: int = 0
    figures: list = field(default_factory=list)
    loop_gains: dict = field(default_factory=dict)
    check: pd.DataFrame = None
    timings: dict = field(default_factory=dict)
    reused: int = 0
    simulated: int = 0
    stability: dict | None = None

    def outcome(self, spec: PaperRun) -> RunOutcome:
        """The outcome of a spec (``keep`` ignored)."""
        return self.outcomes[replace(spec, keep=False)]


#: The data files :func:`reproduce` writes (besides the figures and the report).
DATA_FILES = ("table1.csv", "theory.json", "mismatch.csv", "mismatch_margin.csv",
              "mismatch_signal.csv", "stability.json")
#: The report files.
REPORT_FILES = ("report.md", "report.html")
#: Folder of the resume cache inside the output folder.
CACHE_DIR = ".swdelay-runs"
#: Where the workers draw the figures; each is then moved into ``figures/`` and recorded,
#: so an interrupted run leaves no unrecorded file among the results.
STAGING_DIR = ".swdelay-staging"


def output_names() -> list[str]:
    """Every file :func:`reproduce` writes, relative to the output folder."""
    figs = [f"figures/{stem}.{ext}" for stem in FIGURE_STEMS for ext in FORMATS]
    return [*DATA_FILES, *figs, *REPORT_FILES]


def prepare_output(out) -> OutputFolder:
    """Check the output folder before any work: creatable, writable, no foreign file in the way.

    Raises
    ------
    ConfigurationError
        One line naming the folder or the first file that would be replaced although this
        command did not write it (e.g. a user's own ``report.md``).
    """
    folder = OutputFolder(out)
    folder.check(output_names())
    cache = folder.folder / CACHE_DIR
    if cache.exists() and not cache.is_dir():
        raise ConfigurationError(f"--out {str(folder.folder)!r}: {CACHE_DIR!r} exists and is "
                                 "not a folder")
    return folder


def _prepare_fmu(scenario) -> Path:
    """Build (or find in the cache) the plant FMU once, before the workers start."""
    from fmus.build import build_plant_fmu

    return Path(build_plant_fmu(*scenario.plant.dims))


#: Executors of the runs (:func:`orchestrator.batch.executors.open_executor`).
EXECUTORS = ("processes", "serial")


def reproduce(out, plan: Plan = FULL, progress: bool = True, *,
              resume: bool = True, executor: str = "processes") -> Reproduction:
    """Run the whole reproduction and write every file into ``out``.

    Parameters
    ----------
    out : path-like
        Output folder (created); ``figures/`` goes inside. A file in it that this function
        did not write is never replaced (see :func:`prepare_output`).
    plan : Plan
        :data:`FULL` or :data:`FAST` (or your own).
    progress : bool
        Show a tqdm progress bar on stderr, one per batch of runs (its total is fixed).
    resume : bool
        Reuse the runs finished by an earlier call into the same folder (cache in
        ``out/.swdelay-runs``, keyed by batch run id).
    executor : {"processes", "serial"}
        Where the runs execute (:func:`orchestrator.batch.executors.open_executor`):
        ``plan.workers`` spawned processes, or this process (figures then drawn here too).

    Returns
    -------
    Reproduction

    Raises
    ------
    ConfigurationError
        The output folder cannot be used (raised before any simulation).
    KeyboardInterrupt
        Ctrl-C: the worker processes are stopped before it propagates.
    FMUError
        A run produced no result (its worker raised or died); the error names the run.
    """
    if executor not in EXECUTORS:
        raise ConfigurationError(f"executor: {executor!r} is not one of {', '.join(EXECUTORS)}")
    start = time.perf_counter()
    folder = prepare_output(out)
    out = folder.folder
    repro = Reproduction(out=out, plan=plan)
    scenario = load_paper()
    _prepare_fmu(scenario)
    repro.N_c = int(round(scenario.controller_delay / plan.mismatch_h))
    signal_csv = out / "mismatch_signal.csv"
    horizon = max(plan.mismatch_T, plan.check_T or 0.0)
    extended_signal(scenario.signal(), horizon, plan.seed).to_csv(signal_csv)
    folder.written("mismatch_signal.csv")
    cache = RunCache(out / CACHE_DIR) if resume else None
    extended = SwitchingSignal.from_csv(signal_csv)      # as written: what the file says
    runner = Runner(PaperRunner(extended), scenario.controller_delay, executor,
                    plan.workers, progress, cache)
    with runner:                     # one set of workers for every batch of runs
        _run_everything(repro, runner, scenario)
    repro.outcomes = {s: o for s, o in runner.outcomes.items() if not s.published}
    repro.reused = sum(not s.published for s in runner.reused)
    repro.simulated = sum(not s.published for s in runner.simulated)
    repro.timings["simulations"] = time.perf_counter() - start
    t0 = time.perf_counter()
    write_outputs(repro, folder, plan.workers if executor == "processes" else 0)
    repro.timings["files_and_figures"] = time.perf_counter() - t0
    if plan.stability:
        t0 = time.perf_counter()
        from orchestrator.stability.report import write_json

        repro.stability = exact_stability(scenario)
        write_json(repro.stability, out / "stability.json")
        folder.written("stability.json")
        repro.timings["stability"] = time.perf_counter() - t0
    repro.timings["total"] = time.perf_counter() - start
    for name in write_report(repro):
        folder.written(name)
    return repro

def exact_stability(scenario) -> dict:
    """The exact stability analysis of :mod:`orchestrator.stability` with its default steps.

    The co-simulation cross-checks are left to ``swdelay stability`` (its tests run them);
    coarser steps than the defaults change the periodic verdicts near rho = 1 (at a map step
    of 0.05 s U1's worst signal in the paper's box reads unstable, at 0.02 s and 0.01 s
    stable), so reproduce does not trade them for time.
    """
    from orchestrator.stability import Settings, analyse

    result, _ = analyse(scenario, Settings(crosscheck=False))
    return result


def _run_everything(repro: Reproduction, runner: Runner, scenario) -> None:
    """Table 1, the published oracle, the mismatch grid, then the bisections."""
    plan, N_c = repro.plan, repro.N_c
    t0 = time.perf_counter()
    pspecs, tspecs = published_specs(plan), table_specs(plan)
    mspecs = mismatch_grid_specs(plan, N_c)
    outcomes = runner.run(pspecs + tspecs + mspecs, desc="table 1 and mismatch grid")
    published = {(o.spec.controller, o.spec.dwell): o for o in outcomes[:len(pspecs)]}
    outcomes = outcomes[len(pspecs):]
    repro.table = table1(outcomes[:len(tspecs)])
    compat = {(o.spec.controller, o.spec.dwell): o for o in outcomes[:len(tspecs)]
              if o.spec.discretization == "compat"}
    repro.consistency = consistency(compat, published)
    repro.timings["table_and_grid"] = time.perf_counter() - t0
    repro.theory = theory_constants(scenario)
    repro.loop_gains = loop_gains(scenario)
    mism = [o for s, o in runner.outcomes.items() if s.extended and s.T == plan.mismatch_T]
    if not plan.margins:
        repro.mismatch = mismatch_table(mism, N_c, scenario.controller_delay, verdicts=False)
        return
    t0 = time.perf_counter()
    repro.searches = search_margins(runner, plan, N_c)
    repro.timings["bisection"] = time.perf_counter() - t0
    repro.check = horizon_check(runner, plan, N_c, repro.searches)
    mism = [o for s, o in runner.outcomes.items() if s.extended and s.T == plan.mismatch_T]
    repro.mismatch = mismatch_table(mism, N_c, scenario.controller_delay)
    nominal = {c: runner.outcomes[replace(mismatch_spec(plan, c, "own", N_c, N_c))].stable
               for c in MISMATCH_CONTROLLERS}
    repro.margins = margin_table(repro.searches, nominal)


def write_outputs(repro: Reproduction, folder: OutputFolder, workers: int = 0) -> None:
    """Write the CSV and JSON files and the figures (drawn by ``workers`` processes, or in
    this one for 0)."""
    out = repro.out
    repro.table.to_csv(out / "table1.csv", index=False, float_format="%.10g")
    repro.mismatch.to_csv(out / "mismatch.csv", index=False, float_format="%.10g")
    names = ["table1.csv", "mismatch.csv", "theory.json"]
    if repro.margins is not None:
        repro.margins.to_csv(out / "mismatch_margin.csv", index=False, float_format="%.6g")
        names.append("mismatch_margin.csv")
    (out / "theory.json").write_text(json.dumps(_json_clean(repro.theory), indent=2) + "\n")
    for name in names:
        folder.written(name)
    staging = out / STAGING_DIR
    shutil.rmtree(staging, ignore_errors=True)
    repro.figures = write_figures(repro, workers, staging)
    (out / "figures").mkdir(exist_ok=True)
    for stem in repro.figures:
        for ext in FORMATS:
            os.replace(staging / f"{stem}.{ext}", out / "figures" / f"{stem}.{ext}")
            folder.written(f"figures/{stem}.{ext}")
    shutil.rmtree(staging, ignore_errors=True)


def _json_clean(obj):
    if isinstance(obj, dict):
        return {k: _json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj

