"""`swdelay reproduce`: the paper's Section 4 end to end, with figures and a report.

One call of :func:`reproduce` runs, on the shipped ``paper`` scenario,

- Table 1 (J of (141)) for U1 and U2 with and without dwell knowledge and the exact
  predictor (18), in the published discretisation (``compat``: Euler FMU, left-rule
  controllers, trapezoid J, h = 1e-3) and in the exact one (exact FMU, exact controllers,
  exact J) at several steps h, to show convergence; plus a consistency check of the compat
  pipeline against the NumPy transcription :mod:`orchestrator.published`;
- the Theorem 1 and 2 constants, as the published script computes them and as the paper
  defines them;
- the delay-mismatch study: J and a stability verdict
  (:func:`orchestrator.results.is_stable`) for true delays D around the controller's D_c,
  with the implementable (``history="own"``) and the published (``history="published"``)
  alignment of the controls, and the stability margins by bisection;

and writes ``table1.csv``, ``theory.json``, ``mismatch.csv``, ``mismatch_margin.csv``,
``mismatch_signal.csv``, ``figures/*.png|svg``, ``report.md`` and ``report.html`` into the
output folder.

The package has one module per concern:

- :mod:`~orchestrator.reproduce.plan`: what is run (:class:`Plan`, :class:`PaperRun`);
- :mod:`~orchestrator.reproduce.runner`: a :class:`PaperRun` as a batch task
  (:class:`PaperRunner`, the runner protocol of :mod:`orchestrator.batch`);
- :mod:`~orchestrator.reproduce.execution`: the only place that starts simulations (on
  :mod:`orchestrator.batch`'s executors), :class:`RunOutcome`, the resume cache;
- :mod:`~orchestrator.reproduce.margins`: the bisection of the stability margins;
- :mod:`~orchestrator.reproduce.tables`: Table 1, the theorem constants, the mismatch table;
- :mod:`~orchestrator.reproduce.plots`: which figures, from which runs;
- :mod:`~orchestrator.reproduce.report`, :mod:`~orchestrator.reproduce.mismatch_text`
  (its delay-mismatch section) and :mod:`~orchestrator.reproduce.html`: the text;
- :mod:`~orchestrator.reproduce.driver`: :func:`reproduce`, tying them together.
"""

from orchestrator.reproduce.driver import Reproduction, output_names, prepare_output, reproduce
from orchestrator.reproduce.execution import RunCache, Runner, RunOutcome
from orchestrator.reproduce.margins import (
    MarginSearch,
    find_margin,
    margin_searches,
    margin_table,
    run_searches,
)
from orchestrator.reproduce.plan import (
    FAST,
    FULL,
    MARGIN_COLUMNS,
    MISMATCH_CONTROLLERS,
    PAPER_J,
    PAPER_T,
    TABLE_COLUMNS,
    TABLE_ROWS,
    PaperRun,
    Plan,
    extended_signal,
    mismatch_grid_specs,
    table_specs,
)
from orchestrator.reproduce.report import summary_lines
from orchestrator.reproduce.runner import PaperRunner, run_spec
from orchestrator.reproduce.tables import mismatch_table, table1

__all__ = ["FAST", "FULL", "MARGIN_COLUMNS", "MISMATCH_CONTROLLERS", "PAPER_J", "PAPER_T",
           "TABLE_COLUMNS", "TABLE_ROWS", "MarginSearch", "PaperRun", "Plan", "Reproduction",
           "RunCache", "RunOutcome", "Runner", "extended_signal", "find_margin",
           "margin_searches", "margin_table", "mismatch_grid_specs", "mismatch_table",
           "output_names", "PaperRunner", "prepare_output", "reproduce", "run_searches", "run_spec",
           "summary_lines", "table1", "table_specs"]
