"""Summaries of a batch directory: statistics of J, paired comparisons, figures.

:func:`summarize` reads the per-run records of a batch (see :mod:`orchestrator.store`),
and writes into the directory

- ``summary.md``: per controller variant the number of runs, the fraction that finished
  (``ok``) and the fraction stable, and the median and quantiles of J (141) over the
  finished runs; then the paired comparisons;
- ``j_distributions.png``: J of each variant (box plots over the finished runs), one panel
  per value of the swept parameters (e.g. one per ``plant.D``);
- ``paired_scatter.png``: for each comparison, J of one variant against the other on the
  same plant and signal, with the diagonal.

A *variant* is a controller type plus, for U1 and U2, whether it uses the dwell time
(``"U1"``, ``"U1 no dwell"``, ...). Runs are *paired* when they share ``pair_key``: the
same scenario, overrides other than the controller keys, seed and Monte Carlo sample, i.e.
the same plant and switching signal. "Stable" is the verdict recorded by the batch,
:func:`orchestrator.results.is_stable` (decay ratio below
:data:`~orchestrator.results.STABLE_DECAY_RATIO`).

The records are streamed from ``records.sqlite`` in bounded batches into the few NumPy
columns the statistics need, never as one dict or Python string per record: at 100,000
runs they take about 5 MB (see :func:`load_runs`); ``runs.parquet``, the user-facing
table, is rebuilt first when stale. Every record that cannot be used (a damaged or
missing series file) is named in :attr:`Summary.unreadable` and in ``summary.md``; none
is dropped silently.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from controllers.registry import uses_dwell_time
from orchestrator.batch.spec import CONTROLLER_KEYS
from orchestrator.results import STABLE_DECAY_RATIO
from orchestrator.store import (
    CODED_COLUMNS,
    DB_NAME,
    SUMMARY_COLUMNS,
    RunStore,
    atomic_write,
    param_dtypes,
    refuse_old_layout,
)
from swdelay.errors import ConfigurationError

#: Quantiles of J reported in the table.
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)

#: Paired comparisons (A, B), reported when both variants are present.
COMPARISONS = (("U1", "U1 no dwell"), ("U2", "U2 no dwell"), ("U1", "U2"),
               ("U1 no dwell", "U2 no dwell"), ("U1", "exact"), ("U2", "exact"))

_ORDER = ("U1", "U1 no dwell", "U2", "U2 no dwell", "exact")


@dataclass
class Summary:
    """What :func:`summarize` computed and wrote.

    Attributes
    ----------
    runs : pandas.DataFrame
        The summary table (``runs.parquet``) with a ``variant`` column.
    stats : pandas.DataFrame
        One row per variant (and per value of the other swept parameters).
    pairs : pandas.DataFrame
        One row per paired comparison.
    markdown : str
        The text of ``summary.md``.
    files : list of pathlib.Path
        Files written.
    unreadable : dict
        Run id -> reason, for every record whose stored data cannot be used.
    """

    runs: pd.DataFrame
    stats: pd.DataFrame
    pairs: pd.DataFrame
    markdown: str
    files: list = field(default_factory=list)
    unreadable: dict = field(default_factory=dict)


def variant_of(controller, use_dwell_time) -> str:
    """``"U1"``, ``"U1 no dwell"``, ``"exact"``, ... (the "no dwell" label only for laws with
    the registry flag ``uses_dwell_time``: U1, U2)."""
    if uses_dwell_time(controller) and not pd.isna(use_dwell_time) and not use_dwell_time:
        return f"{controller} no dwell"
    return str(controller)


#: Rows per batch when streaming the records.
SCAN_BATCH = 16_384


def _categorical(codes: np.ndarray, values: list) -> pd.Categorical:
    """Categorical of codes into ``values``, keeping only the values that occur (in the
    order of their first occurrence); -1 stays missing."""
    present = np.unique(codes[codes >= 0], return_index=True)
    order = present[0][np.argsort(present[1])] if codes.size else present[0]
    remap = np.full(len(values) + 1, -1, dtype=np.int32)
    remap[order] = np.arange(order.size, dtype=np.int32)
    return pd.Categorical.from_codes(remap[codes], categories=[values[i] for i in order])


def _nullable(data: np.ndarray, null: np.ndarray, dtype: str):
    """A pandas nullable array (``Int64``, ``boolean``) from values and a null mask."""
    if dtype == "boolean":
        return pd.arrays.BooleanArray(data == 1, null)
    return pd.arrays.IntegerArray(data, null)


def _param_column(sets: list[dict], key: str, dtype: str, codes: np.ndarray):
    """Column ``key`` of the rows from the distinct params ``sets`` and each row's code."""
    values = [p.get(key) for p in sets]
    if dtype == "string":
        text = [v if v is None or isinstance(v, str) else json.dumps(v) for v in values]
        distinct = sorted({t for t in text if t is not None}, key=text.index)
        per_set = np.array([-1 if t is None else distinct.index(t) for t in text] + [-1],
                           dtype=np.int32)
        return _categorical(per_set[codes], distinct)
    if dtype == "float64":
        return np.array([np.nan if v is None else float(v) for v in values])[codes]
    return pd.array(values, dtype=dtype).take(codes)


def load_runs(out_dir) -> tuple[pd.DataFrame, dict[str, str]]:
    """(the batch's runs as compact columns with a ``variant`` column, unreadable records).

    The rows are streamed from ``records.sqlite`` in run-id order, :data:`SCAN_BATCH` at a
    time (:meth:`~orchestrator.store.RunStore.summary_columns`), as NumPy arrays of the
    columns the statistics need and nothing else: J as float64, ``stable`` as bool (a
    missing verdict counts as not stable), ``seed``, ``sample`` and ``use_dwell_time`` as
    nullable ints and booleans, the strings and ``pair_key`` as integer codes made by
    SQLite, the swept parameters once per distinct set; no Python object per row is kept.
    ``runs.parquet`` is rebuilt first (when stale and no batch holds the directory) so that
    it matches. Rows whose series file is damaged or missing are left out and returned by
    run id with the reason.
    """
    root = Path(out_dir)
    refuse_old_layout(root)
    if not (root / DB_NAME).is_file():
        raise ConfigurationError(f"{str(out_dir)!r}: not a batch directory (no {DB_NAME}; "
                                 "no run records)")
    with RunStore(root, create=False) as store:
        if not store.count():
            raise ConfigurationError(f"{str(out_dir)!r}: no run records")
        try:
            with store.lock():
                store.write_summary(if_stale=True)
        except ConfigurationError:
            if not store.summary_path.is_file():
                raise
        unreadable = store.damaged()
        values, batches = store.summary_columns(exclude=unreadable, batch=SCAN_BATCH)
        parts = list(batches)
    ints = np.concatenate([i for i, _ in parts]) if parts else np.zeros(
        (0, len(CODED_COLUMNS)), dtype=np.int64)
    col = {name: ints[:, k] for k, name in enumerate(CODED_COLUMNS)}
    runs = pd.DataFrame({
        "controller": _categorical(col["controller"], values["controller"]),
        "use_dwell_time": _nullable(col["use_dwell_time"], col["use_dwell_time"] == 2,
                                    "boolean"),
        "seed": _nullable(col["seed"], col["seed_null"] == 1, "Int64"),
        "sample": _nullable(col["sample"], col["sample_null"] == 1, "Int64"),
        "status": _categorical(col["status"], values["status"]),
        "J": np.concatenate([j for _, j in parts]) if parts else np.zeros(0),
        "stable": col["stable"] == 1, "pair_key": col["pair"]})
    sets = values["params"]
    for key, dtype in param_dtypes(sets).items():
        runs[key] = _param_column(sets, key, dtype, col["params"])
    runs["variant"] = _variants(runs["controller"], runs["use_dwell_time"])
    return runs, unreadable


def _variants(controller: pd.Categorical, use_dwell) -> pd.Categorical:
    """The variant of each row, from the few distinct (controller, use_dwell_time)."""
    dwell = use_dwell.to_numpy(dtype=float, na_value=np.nan)
    ctrl = np.asarray(pd.Categorical(controller).codes)
    combo = ctrl.astype(np.int64) * 3 + np.where(np.isnan(dwell), 2, dwell).astype(np.int64)
    keys, first, inverse = np.unique(combo, return_index=True, return_inverse=True)
    names = [variant_of(controller[i], use_dwell.iloc[i]) for i in first]
    labels = sorted(set(names), key=names.index)
    codes = np.array([labels.index(n) for n in names], dtype=np.int32)[inverse]
    return pd.Categorical.from_codes(codes, categories=labels)


def _group_columns(runs: pd.DataFrame) -> list[str]:
    """Swept parameters (other than the controller keys) that take several values."""
    params = [c for c in runs.columns if c not in SUMMARY_COLUMNS and c != "variant"
              and c not in CONTROLLER_KEYS]
    return [c for c in params if runs[c].nunique(dropna=False) > 1]


def _variant_rank(name: str) -> tuple:
    return (_ORDER.index(name) if name in _ORDER else len(_ORDER), name)


def variant_stats(runs: pd.DataFrame) -> pd.DataFrame:
    """Per variant (and swept-parameter value): counts, fraction stable, quantiles of J."""
    keys = ["variant"] + _group_columns(runs)
    rows = []
    for key, grp in runs.groupby(keys, sort=False, dropna=False, observed=True):
        key = key if isinstance(key, tuple) else (key,)
        J = grp.loc[grp["status"] == "ok", "J"].to_numpy(dtype=float)
        row = dict(zip(keys, key))
        row.update(runs=len(grp), ok=int((grp["status"] == "ok").sum()),
                   stable=float(grp["stable"].mean()),
                   mean=float(J.mean()) if J.size else np.nan)
        qs = np.quantile(J, QUANTILES) if J.size else [np.nan] * len(QUANTILES)
        row.update({_qname(q): float(v) for q, v in zip(QUANTILES, qs)})
        rows.append(row)
    stats = pd.DataFrame(rows)
    order = sorted(range(len(stats)), key=lambda i: (_variant_rank(stats["variant"][i]),
                                                      tuple(str(stats[k][i]) for k in keys[1:])))
    return stats.iloc[order].reset_index(drop=True)


def _qname(q: float) -> str:
    return "median" if q == 0.5 else f"q{round(q * 100):02d}"


def _first_j_per_pair(runs: pd.DataFrame, ok: np.ndarray, variant: str
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(sorted pair codes, J of the first finished run of ``variant`` with each code)."""
    mask = ok & (runs["variant"] == variant).to_numpy() & (runs["pair_key"].to_numpy() >= 0)
    J = runs["J"].to_numpy()[mask]
    keep = ~np.isnan(J)
    keys, first = np.unique(runs["pair_key"].to_numpy()[mask][keep], return_index=True)
    return keys, J[keep][first]


def paired_table(runs: pd.DataFrame) -> tuple[dict, pd.DataFrame]:
    """(J of A and of B on their common pairs, by comparison (A, B); the comparisons).

    Runs pair up by ``pair_key``; of several finished runs of one variant with the same
    key the first (in run-id order) counts.
    """
    ok = (runs["status"] == "ok").to_numpy()
    per_variant = {v: _first_j_per_pair(runs, ok, v) for v in runs["variant"].unique()}
    both, rows = {}, []
    for a, b in COMPARISONS:
        if a not in per_variant or b not in per_variant:
            continue
        (ka, ja), (kb, jb) = per_variant[a], per_variant[b]
        _, ia, ib = np.intersect1d(ka, kb, assume_unique=True, return_indices=True)
        if not ia.size:
            continue
        ja, jb = ja[ia], jb[ib]
        ratio = ja / jb
        both[(a, b)] = (ja, jb)
        rows.append({"A": a, "B": b, "pairs": int(ia.size),
                     "median J_A/J_B": float(np.median(ratio)),
                     "q05 J_A/J_B": float(np.quantile(ratio, 0.05)),
                     "q95 J_A/J_B": float(np.quantile(ratio, 0.95)),
                     "fraction J_A < J_B": float(np.mean(ja < jb)),
                     "median J_A - J_B": float(np.median(ja - jb))})
    return both, pd.DataFrame(rows)


def markdown_table(df: pd.DataFrame, digits: int = 4) -> str:
    """A GitHub Markdown table (numbers with ``digits`` significant digits)."""
    def cell(v):
        if isinstance(v, (float, np.floating)):
            return "" if np.isnan(v) else f"{v:.{digits}g}"
        return "" if v is None or v is pd.NA else str(v)

    head = "| " + " | ".join(map(str, df.columns)) + " |"
    rule = "|" + "|".join("---:" if pd.api.types.is_numeric_dtype(df[c]) else "---"
                          for c in df.columns) + "|"
    body = ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, rule, *body])


def _describe(runs: pd.DataFrame) -> str:
    counts = runs["status"].value_counts(sort=False).sort_values(ascending=False,
                                                                 kind="stable")
    statuses = ", ".join(f"{k} {v}" for k, v in counts.items())
    drawn = runs.dropna(subset=["sample"])
    signals = len(drawn[["seed", "sample"]].drop_duplicates())
    seeds = ", ".join(str(s) for s in sorted(drawn["seed"].dropna().unique()))
    text = f"{len(runs)} runs ({statuses})"
    if signals:
        text += f"; {signals} random switching signals (seed {seeds})"
    return text + "."


def _markdown(runs, stats, pairs, unreadable: dict) -> str:
    cols = [c for c in stats.columns if c not in ("mean",)] + ["mean"]
    parts = ["# Batch summary", "", _describe(runs), "",
             "J (141) over the runs that finished; *stable*: fraction of all runs whose "
             "|x| decays over the second half of the horizon (decay ratio < "
             f"{STABLE_DECAY_RATIO:g}).", "", markdown_table(stats[cols])]
    if not pairs.empty:
        parts += ["", "## Paired comparisons (same plant and switching signal)", "",
                  markdown_table(pairs)]
    if unreadable:
        parts += ["", f"## Unreadable records ({len(unreadable)}, left out of the tables; "
                  "rerun the batch to redo them)", ""]
        parts += [f"- `{rid}`: {why}" for rid, why in sorted(unreadable.items())]
    return "\n".join(parts) + "\n"


def _panels(runs: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """(title, rows) per combination of the swept parameters (one panel without any)."""
    keys = _group_columns(runs)
    if not keys:
        return [("", runs)]
    out = []
    for key, grp in runs.groupby(keys, sort=True, dropna=False, observed=True):
        key = key if isinstance(key, tuple) else (key,)
        out.append((", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                              for k, v in zip(keys, key)), grp))
    return out


def _figure_distributions(runs: pd.DataFrame, path: Path) -> Path:
    from matplotlib.figure import Figure

    ok = runs[runs["status"] == "ok"]
    panels = _panels(ok)
    names = sorted(ok["variant"].unique(), key=_variant_rank)
    cols = min(len(panels), 4)
    rows = int(np.ceil(len(panels) / cols))
    width = 1.2 * max(len(names), 3) + 1.2
    fig = Figure(figsize=(width * cols, 3.4 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False, sharey=True).ravel())
    for ax, (title, grp) in zip(axes, panels):
        data = [grp.loc[grp["variant"] == n, "J"].to_numpy(dtype=float) for n in names]
        ax.boxplot(data, tick_labels=names, whis=(5, 95), showfliers=True,
                   flierprops={"markersize": 2, "alpha": 0.4})
        ax.set_yscale("log")
        finite = np.concatenate([d for d in data if d.size] or [np.ones(1)])
        readable_log_axis(ax.yaxis, float(finite.min()), float(finite.max()))
        ax.set_title(title or f"{len(grp)} finished runs", fontsize=9)
        ax.grid(True, which="both", axis="y", alpha=0.3)
        ax.tick_params(axis="x", labelrotation=30)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    axes[0].set_ylabel("J (141)")
    fig.suptitle(f"J per controller ({len(ok)} finished runs; whiskers 5-95 %)")
    return _save(fig, path)


def readable_log_axis(axis, lo: float, hi: float) -> None:
    """Label a log axis over data in [lo, hi] with plain numbers at readable steps.

    The default log axis labels only powers of ten, so a range inside one decade (J from
    300 to 900) shows no number at all. Labels go at 1, 2, 3, 5 and 7 times 10^k when the
    data span at most one decade (6, 8 and 9 times 10^k would sit too close to their
    neighbours for the labels not to overlap), at 1, 2 and 5 times 10^k up to three
    decades, and at the powers of ten beyond.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    decades = np.log10(max(hi, 1e-300) / max(lo, 1e-300)) if lo > 0 and hi > 0 else 9.0
    subs = ((1.0, 2.0, 3.0, 5.0, 7.0) if decades <= 1 else (1.0, 2.0, 5.0) if decades <= 3
            else (1.0,))
    axis.set_major_locator(LogLocator(base=10, subs=subs))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10) * 1.0))
    axis.set_minor_formatter(NullFormatter())


def _figure_scatter(both: dict, pairs: pd.DataFrame, path: Path) -> Path | None:
    from matplotlib.figure import Figure

    if pairs.empty:
        return None
    n = len(pairs)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(3.6 * cols, 3.4 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax, (_, p) in zip(axes, pairs.iterrows()):
        ja, jb = both[(p["A"], p["B"])]
        ax.scatter(jb, ja, s=6, alpha=0.5)
        lo, hi = float(min(ja.min(), jb.min())), float(max(ja.max(), jb.max()))
        ax.plot([lo, hi], [lo, hi], color="k", lw=0.8)
        ax.set(xscale="log", yscale="log", xlabel=f"J {p['B']}", ylabel=f"J {p['A']}",
               title=f"{p['A']} vs {p['B']}: {p['fraction J_A < J_B']:.0%} below")
        for axis in (ax.xaxis, ax.yaxis):
            readable_log_axis(axis, lo, hi)
    for ax in axes[n:]:
        ax.set_visible(False)
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    atomic_write(path, lambda p: fig.savefig(p, dpi=130, format="png"))
    return path


def summarize(out_dir) -> Summary:
    """Write ``summary.md``, ``j_distributions.png``, ``paired_scatter.png`` into a batch dir.

    Parameters
    ----------
    out_dir : path
        A directory written by :func:`orchestrator.batch.run_batch`.

    Returns
    -------
    Summary
    """
    root = Path(out_dir)
    runs, unreadable = load_runs(root)
    stats = variant_stats(runs)
    both, pairs = paired_table(runs)
    text = _markdown(runs, stats, pairs, unreadable)
    files = [atomic_write(root / "summary.md", lambda p: Path(p).write_text(text))]
    files.append(_figure_distributions(runs, root / "j_distributions.png"))
    scatter = _figure_scatter(both, pairs, root / "paired_scatter.png")
    if scatter is None:
        with contextlib.suppress(FileNotFoundError):
            (root / "paired_scatter.png").unlink()
    else:
        files.append(scatter)
    return Summary(runs, stats, pairs, text, files, unreadable)
