"""fmus/plant/readme.md lists every variable with the value references of the table."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from fmus.variables import plant_variables

README = Path(__file__).resolve().parents[2] / "fmus" / "plant" / "readme.md"
ROW = re.compile(r"^\| `(?P<name>\w+)` \|(?P<type>[^|]+)\|[^|]+\| `(?P<vr2>[^`]+)` \| "
                 r"`(?P<vr3>\d+)` \|")


def _evaluate(expression: str, n: int, m: int, p: int) -> int:
    """An integer expression in n, m, p with + and * only (no eval of arbitrary text)."""
    tree = ast.parse(expression, mode="eval")
    allowed = (ast.Expression, ast.BinOp, ast.Add, ast.Mult, ast.Name, ast.Load, ast.Constant)
    assert all(isinstance(node, allowed) for node in ast.walk(tree)), expression
    return eval(compile(tree, "<readme>", "eval"), {"__builtins__": {}}, {"n": n, "m": m, "p": p})


def _rows() -> dict[str, dict]:
    rows = {}
    for line in README.read_text(encoding="utf-8").splitlines():
        match = ROW.match(line)
        if match:
            rows[match["name"]] = match.groupdict()
    return rows


@pytest.mark.parametrize("dims", [(1, 1, 1), (2, 1, 3), (3, 2, 4), (5, 3, 2)])
def test_readme_variables_match_the_table(dims):
    rows = _rows()
    table = plant_variables(*dims)
    assert list(rows) == [v.name for v in table]
    for var in table:
        row = rows[var.name]
        assert _evaluate(row["vr2"], *dims) == var.vr2, var.name
        assert int(row["vr3"]) == var.vr3, var.name
        assert row["type"].split()[0] == var.type, var.name


def test_readme_names_both_fmi_versions_and_the_guard():
    text = README.read_text(encoding="utf-8")
    assert "FMI 2.0 and FMI 3.0" in text and "The divergence guard" in text
    assert "swdelay_plant_n<n>_m<m>_p<p>" in text
