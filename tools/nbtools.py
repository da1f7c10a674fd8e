"""Write a notebook from a list of (kind, source) cells, stored clean (no outputs).

The series is authored in plain Python: ``tools/notebooks/nbNN_*.py`` lists each notebook's
cells and writes ``notebooks/NN_*.ipynb`` when run. A code cell whose source starts with
``# parameters`` is tagged ``parameters`` for papermill.
"""
from __future__ import annotations

import sys
from pathlib import Path

import nbformat


def write_notebook(path: str | Path, cells: list[tuple[str, str]]) -> None:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "esd-kit", "display_name": "Python (ESD kit)", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    for kind, src in cells:
        src = src.strip("\n")
        if kind == "md":
            nb.cells.append(nbformat.v4.new_markdown_cell(src))
        else:
            cell = nbformat.v4.new_code_cell(src)
            if src.startswith("# parameters"):
                cell.metadata["tags"] = ["parameters"]
            nb.cells.append(cell)
    for i, cell in enumerate(nb.cells):  # stable ids keep diffs small
        cell["id"] = f"cell-{i:02d}"
    nbformat.validate(nb)
    Path(path).write_text(nbformat.writes(nb) + "\n")


if __name__ == "__main__":  # pragma: no cover
    print(__doc__, file=sys.stderr)
