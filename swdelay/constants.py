"""Option names and limits that more than one layer checks: defined once, here."""

from __future__ import annotations

#: Controller discretisations: matrix exponentials (default) or the published scripts'
#: forward-Euler / left-Riemann scheme.
DISCRETIZATIONS = ("exact", "compat")

#: Input-history alignments of the predictors: the controller's own past outputs, or the
#: published scripts' alignment (which needs the plant's true delay).
HISTORIES = ("own", "published")

#: Plant integrators and their FMI Integer codes.
INTEGRATORS = {"exact": 1, "euler": 2}

#: Matrix norms accepted by the design and theory helpers.
NORMS = (2, 1, "inf", "fro")

#: Largest delay-buffer length the plant FMU accepts (PLANT_MAX_BUFFER_LIMIT in C).
MAX_BUFFER_LIMIT = 100_000_000

#: Loops a run can take: the Python loop (the reference, any controller) or the compiled
#: engine (the whole run in one C call).
ENGINES = ("python", "compiled")

#: What a batch keeps of each run besides its record, from least to most.
STORE_LEVELS = ("summary", "decimated", "full")
