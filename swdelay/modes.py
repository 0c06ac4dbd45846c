"""The one parser of a plant's ``[[plant.modes]]`` tables (A_i, B_i of plant (1)).

Used by the scenario loader (``orchestrator.scenario``) and by
``fmus.spec.PlantSpec.from_mapping``, so a scenario file means the same plant on both
paths. n comes from the first A, m from the first B; a flat list of n numbers given for
an n x 1 matrix (``B = [0, 1]``) is read as a column.
"""

from __future__ import annotations

import numpy as np

from swdelay.validation import Problems


def column_if_flat(value, n: int):
    """A flat list of n numbers given for an n x 1 matrix (e.g. ``B = [0, 1]``) as a column."""
    if isinstance(value, list) and len(value) == n and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return [[v] for v in value]
    return value


def parse_modes(modes_raw: list, problems: Problems, where: str = "plant.modes"):
    """Return (list of (A_i, B_i) float arrays or None, (n, m) or None).

    Parameters
    ----------
    modes_raw : list of mapping
        The ``[[plant.modes]]`` tables, each with ``A`` (n x n) and ``B`` (n x m).
    problems : Problems
        Collects every problem, named by TOML path (``plant.modes[2].B: 3 rows,
        expected 2``; modes are numbered from 1).
    where : str
        The path prefix used in messages.
    """
    first = modes_raw[0] if modes_raw else None
    if not isinstance(first, dict) or "A" not in first or "B" not in first:
        for key in ("A", "B"):
            if not isinstance(first, dict) or key not in first:
                problems.add(f"{where}[1].{key}: required")
        return None, None
    A1 = problems.array(first["A"], f"{where}[1].A", 2)
    if A1 is None:
        return None, None
    n = A1.shape[0]
    if A1.shape != (n, n):
        problems.add(f"{where}[1].A: shape {A1.shape}, expected a square matrix",
                     dimension=True)
        return None, None
    B1 = problems.array(column_if_flat(first["B"], n), f"{where}[1].B", 2, (n, None))
    if B1 is None:
        return None, None
    m = B1.shape[1]
    out, ok = [], True
    for i, table in enumerate(modes_raw):
        path = f"{where}[{i + 1}]"
        if not isinstance(table, dict):
            problems.add(f"{path}: expected a table with A and B")
            ok = False
            continue
        for key in ("A", "B"):
            if key not in table:
                problems.add(f"{path}.{key}: required")
        A = problems.array(table.get("A"), f"{path}.A", 2, (n, n)) if "A" in table else None
        B = (problems.array(column_if_flat(table["B"], n), f"{path}.B", 2, (n, m))
             if "B" in table else None)
        ok = ok and A is not None and B is not None
        if ok:
            out.append((np.asarray(A, dtype=float), np.asarray(B, dtype=float)))
    return (out if ok else None), (n, m)
