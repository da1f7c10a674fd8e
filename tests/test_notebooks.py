"""Notebooks are jupytext pairs stored clean: ``NN_name.py`` (percent format) beside ``NN_name.ipynb``.

A pair must hold the same cells (edit either side in JupyterLab with jupytext installed, or run
``jupytext --sync notebooks/*.py``), the ``.ipynb`` must have no outputs, and the parameters cell
must be tagged for papermill.
"""
from pathlib import Path

import jupytext
import nbformat
import papermill as pm
import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
PAIRS = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.py"))


def test_every_notebook_is_a_pair():
    scripts = {p.stem for p in PAIRS}
    notebooks = {p.stem for p in NOTEBOOKS.glob("*.ipynb")}
    assert scripts, "no notebooks found"
    assert scripts == notebooks, f"unpaired: {sorted(scripts ^ notebooks)} (run jupytext --sync notebooks/*.py)"


def cells(nb):
    return [(c.cell_type, c.source.strip(), sorted(c.metadata.get("tags", []))) for c in nb.cells]


@pytest.mark.parametrize("script", PAIRS, ids=lambda p: p.stem)
def test_pair_holds_the_same_cells(script):
    from_script = jupytext.read(script)
    from_ipynb = nbformat.read(script.with_suffix(".ipynb"), as_version=4)
    a, b = cells(from_script), cells(from_ipynb)
    assert len(a) == len(b), f"{script.stem}: {len(a)} cells in the .py, {len(b)} in the .ipynb (jupytext --sync)"
    for i, (x, y) in enumerate(zip(a, b)):
        assert x == y, f"{script.stem} cell {i} differs between the .py and the .ipynb (jupytext --sync)"


@pytest.mark.parametrize("script", PAIRS, ids=lambda p: p.stem)
def test_notebook_is_stored_clean(script):
    nb = nbformat.read(script.with_suffix(".ipynb"), as_version=4)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert not cell.get("outputs"), f"{script.stem} cell {i} has outputs; clear them before committing"
            assert cell.get("execution_count") is None, f"{script.stem} cell {i} has an execution count"


@pytest.mark.parametrize("script", PAIRS, ids=lambda p: p.stem)
def test_parameters_cell_for_papermill(script):
    nb = nbformat.read(script.with_suffix(".ipynb"), as_version=4)
    tagged = [c for c in nb.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(tagged) == 1, f"{script.stem} needs exactly one cell tagged 'parameters'"
    params = pm.inspect_notebook(str(script.with_suffix(".ipynb")))
    assert {"preset", "overrides", "run_dir"} <= set(params), f"{script.stem} parameters: {sorted(params)}"


@pytest.mark.parametrize("script", PAIRS, ids=lambda p: p.stem)
def test_markdown_uses_only_mathjax_safe_macros(script):
    """JupyterLab's MathJax has no \\bm (it renders as a red error): bold symbols are \\boldsymbol."""
    text = script.read_text()
    assert "\\bm " not in text and "\\bm{" not in text, f"{script.stem}: use \\boldsymbol instead of \\bm"
