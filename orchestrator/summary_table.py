"""The columns and types of ``runs.parquet``, the one-row-per-run summary table.

:data:`SUMMARY_COLUMNS` fixes the leading columns and their pandas dtypes; the columns of
:data:`SPEC_COLUMNS` (the run's ``engine``) follow, then one column per swept parameter,
typed by :func:`param_dtypes`. :mod:`orchestrator.store` writes
the table from ``records.sqlite`` with :func:`arrow_column`; :func:`summary_frame` builds
the same table from record dicts.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable

import pandas as pd

#: Columns of ``runs.parquet`` in this order (swept parameters follow, sorted by key).
SUMMARY_COLUMNS = {
    "run_id": "string", "controller": "string", "use_dwell_time": "boolean",
    "seed": "Int64", "sample": "Int64", "status": "string", "J": "float64",
    "final_state_norm": "float64", "max_state_norm": "float64",
    "initial_state_norm": "float64", "decay_ratio": "float64", "stable": "boolean",
    "wall_s": "float64", "error": "string",
    "attempts": "Int64", "pair_key": "string", "fmu_sha256": "string",
    "host": "string", "pid": "Int64", "finished": "string",
    "J_trapezoid": "float64", "series": "string",
}


#: Columns of the run spec beyond its overrides, after :data:`SUMMARY_COLUMNS`: the loop
#: engine (``python`` or ``compiled``; null for a record written before the column
#: existed). Not a summary column but a property of the spec, like a swept parameter:
#: :func:`orchestrator.analysis.summarize` groups by it when a directory holds runs of
#: several engines (``--append``), so runs of different engines are never pooled.
SPEC_COLUMNS = {"engine": "string"}

#: The columns before the swept parameters': :data:`SUMMARY_COLUMNS`, then
#: :data:`SPEC_COLUMNS`.
LEADING_COLUMNS = {**SUMMARY_COLUMNS, **SPEC_COLUMNS}


def arrow_column(values, dtype: str):
    """An Arrow array of one summary column from SQLite values (or parameter values)."""
    import pyarrow as pa

    if dtype == "boolean":
        return pa.array([None if v is None else bool(v) for v in values], pa.bool_())
    if dtype == "Int64":
        return pa.array(values, pa.int64())
    if dtype == "float64":
        return pa.array([None if v is None else float(v) for v in values], pa.float64())
    return pa.array([v if v is None or isinstance(v, str) else json.dumps(v)
                     for v in values], pa.string())


def _kind_of(value) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    return "other"


def param_dtypes(param_sets: Iterable[dict]) -> dict[str, str]:
    """Column dtype of each swept parameter (sorted by key) over the given params dicts.

    ``boolean``, ``Int64`` or ``float64`` when every non-null value is of that kind (ints
    and floats mixed give ``float64``), else ``string``; keys that are also summary
    columns are left out. A key of :data:`SPEC_COLUMNS` is kept:
    :meth:`orchestrator.store.RunStore.summary_columns` passes the run's engine with its
    parameters, so that :mod:`orchestrator.analysis` treats it like a swept parameter.
    """
    kinds: dict[str, set] = {}
    for params in param_sets:
        for key, value in params.items():
            kinds.setdefault(key, set()).add(_kind_of(value))
    return {k: _param_dtype(kinds[k]) for k in sorted(set(kinds) - set(SUMMARY_COLUMNS))}


def _param_dtype(kinds: set) -> str:
    present = kinds - {"none"}
    if present == {"bool"}:
        return "boolean"
    if present == {"int"}:
        return "Int64"
    if present and present <= {"int", "float"}:
        return "float64"
    return "string"


def summary_frame(rows: list[dict], dtypes: dict[str, str] | None = None) -> pd.DataFrame:
    """The summary table of records: :data:`SUMMARY_COLUMNS`, :data:`SPEC_COLUMNS`, then
    one column per param.

    Parameters
    ----------
    rows : list of dict
        Records; swept parameters are under ``params`` (override key -> value).
    dtypes : dict, optional
        Parameter column -> dtype; inferred from ``rows`` when omitted. Keys of
        :data:`SUMMARY_COLUMNS` and :data:`SPEC_COLUMNS` are left out.
    """
    base = {col: [r.get(col) for r in rows] for col in LEADING_COLUMNS}
    frame = pd.DataFrame(base).astype(LEADING_COLUMNS)
    if dtypes is None:
        kinds: dict[str, set] = {}
        for r in rows:
            for k, v in (r.get("params") or {}).items():
                kinds.setdefault(k, set()).add(_kind_of(v))
        dtypes = {k: _param_dtype(kinds[k]) for k in sorted(kinds)}
    dtypes = {k: v for k, v in dtypes.items() if k not in LEADING_COLUMNS}
    for key, dtype in dtypes.items():
        values = [(r.get("params") or {}).get(key) for r in rows]
        if dtype == "string":
            values = [v if v is None or isinstance(v, str) else json.dumps(v) for v in values]
        elif dtype == "float64":
            values = [math.nan if v is None else float(v) for v in values]
        frame[key] = pd.Series(values, dtype=dtype)
    return frame
