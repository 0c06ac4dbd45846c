"""The one table ``benchmarks/run.py`` prints: rows of ours vs the naive baseline."""

from __future__ import annotations

from dataclasses import dataclass

COLUMNS = ("measurement", "case", "ours", "naive", "naive/ours", "target", "status")


@dataclass(frozen=True)
class Row:
    """One line of the table.

    Attributes
    ----------
    measurement : str
        What was timed (``"U2 alone"``, ``"co-sim step U1"``, ...).
    case : str
        The sizes (``"n=2 m=1 p=3 D/h=1000"``).
    ours, naive : str
        Formatted values (``"3.1 us"``); ``""`` when not measured.
    ratio : str
        naive / ours, formatted as ``"123x"`` (``""`` when not applicable).
    target : str
    status : str
        ``"met"``, ``"MISSED"`` or ``""``.
    """

    measurement: str
    case: str
    ours: str = ""
    naive: str = ""
    ratio: str = ""
    target: str = ""
    status: str = ""

    def cells(self) -> tuple[str, ...]:
        """The row's cells in :data:`COLUMNS` order."""
        return (self.measurement, self.case, self.ours, self.naive, self.ratio, self.target,
                self.status)


def us(seconds: float | None) -> str:
    """Format a per-step time in microseconds (``""`` for None)."""
    if seconds is None:
        return ""
    value = seconds * 1e6
    return f"{value:.3g} us" if value < 1000 else f"{value:,.0f} us"


def times(ratio: float | None) -> str:
    """Format a ratio as ``"12.3x"`` (``""`` for None)."""
    if ratio is None:
        return ""
    return f"{ratio:.3g}x" if ratio < 1000 else f"{ratio:,.0f}x"


def status(ok: bool | None) -> str:
    """``"met"``, ``"MISSED"`` or ``""`` (not judged)."""
    if ok is None:
        return ""
    return "met" if ok else "MISSED"


def render(rows: list[Row]) -> str:
    """Render the rows as one Markdown table (aligned, readable in a terminal)."""
    cells = [COLUMNS] + [r.cells() for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(COLUMNS))]
    lines = []
    for index, line in enumerate(cells):
        lines.append("| " + " | ".join(c.ljust(w) for c, w in zip(line, widths)) + " |")
        if index == 0:
            lines.append("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)
