"""Small text helpers of the report: Markdown tables and number formats."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence


def md_table(header: Sequence[str], rows: Iterable[Sequence]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def pct(a: float, b: float) -> str:
    return f"{100 * (a - b) / b:+.2f} %" if math.isfinite(a) and b else "n/a"


def fmt_value(v: float, fmt: str = ".2f") -> str:
    return format(v, fmt) if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"


def j_text(J: float) -> str:
    """J with one decimal, or in e-notation when the run blew up."""
    if not math.isfinite(J):
        return "diverged"
    return f"{J:.1f}" if abs(J) < 1e6 else f"{J:.2e}"
