"""Tables for the notebooks: shown as a table by JupyterLab (Markdown), as aligned text elsewhere.

A fixed-width ``print`` of many columns wraps at notebook width into misaligned lines; a
:class:`Table` lets the front end lay the columns out instead::

    display(Table(["room", "score"], [["FloorPlan401", 0.93], ["FloorPlan426", 0.88]]))
"""
from __future__ import annotations

from collections.abc import Sequence


def cell_text(value, digits: int = 3) -> str:
    """One cell as text: floats to ``digits`` decimals, lists joined by commas, the rest str()."""
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    if isinstance(value, (list, tuple, set, frozenset)):
        return ", ".join(cell_text(v, digits) for v in value)
    return "" if value is None else str(value)


def markdown_cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell: pipes escaped, line breaks as spaces."""
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


class Table:
    """Rows under named columns; ``_repr_markdown_`` for JupyterLab, ``repr`` aligned plain text.

    Args:
        columns: the header, one name per column.
        rows: one sequence of cell values per row, as many as ``columns``.
        digits: decimals of float cells.
        align: per column "l" or "r" (default: right for numbers, left for the rest, from row 0).
    """

    def __init__(self, columns: Sequence[str], rows: Sequence[Sequence], digits: int = 3,
                 align: str | None = None):
        self.columns = [str(c) for c in columns]
        bad = [i for i, r in enumerate(rows) if len(r) != len(self.columns)]
        if bad:
            raise ValueError(f"rows {bad} do not have the {len(self.columns)} cells of {self.columns}")
        self.cells = [[cell_text(v, digits) for v in r] for r in rows]
        first = rows[0] if rows else [""] * len(self.columns)
        self.align = align or "".join("r" if isinstance(v, (int, float)) else "l" for v in first)
        if len(self.align) != len(self.columns) or set(self.align) - {"l", "r"}:
            raise ValueError(f"align needs one of 'l' or 'r' per column, got {self.align!r}")

    def _repr_markdown_(self) -> str:
        rule = ["---:" if a == "r" else "---" for a in self.align]
        lines = [self.columns, rule, *self.cells]
        return "\n".join("| " + " | ".join(markdown_cell(c) for c in line) + " |" for line in lines)

    def __repr__(self) -> str:
        widths = [max(len(c) for c in col) for col in zip(self.columns, *self.cells)]

        def line(cells):
            return "  ".join(c.rjust(w) if a == "r" else c.ljust(w)
                             for c, w, a in zip(cells, widths, self.align)).rstrip()

        return "\n".join([line(self.columns), line(["-" * w for w in widths]), *map(line, self.cells)])
