"""Notebooks are stored clean: ``NN_name.py`` (jupytext percent format) is the only committed form.

The ``NN_name.ipynb`` beside each is made on demand (``make notebooks``, or JupyterLab through the
jupytext pairing in ``notebooks/jupytext.toml``) and git-ignored, so running and saving a notebook in
JupyterLab can never put outputs or widget state into git. The ``.py`` must already be in the form
jupytext writes (else saving in JupyterLab would change it), and the parameters cell must be tagged
for papermill.
"""
import shutil
import subprocess
from pathlib import Path

import jupytext
import papermill as pm
import pytest
from jupytext.config import load_jupytext_config

from esd_lib.reproduce import notebook_series, write_ipynb

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
SCRIPTS = notebook_series(NOTEBOOKS)
#: JupyterLab at 1280x800 with the file browser open shows about 100 characters of code before wrapping.
MAX_CODE_LINE = 100


def git(*args) -> subprocess.CompletedProcess:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True)


def test_the_series_is_there():
    assert [p.name[:2] for p in SCRIPTS] == [f"{i:02d}" for i in range(len(SCRIPTS))] and len(SCRIPTS) >= 9


def test_only_the_percent_scripts_are_committed():
    tracked = git("ls-files", "notebooks").stdout.split()
    assert tracked, "git lists no notebooks"
    assert not [t for t in tracked if t.endswith(".ipynb")], f"committed .ipynb: {tracked}"
    ignored = git("check-ignore", "notebooks/00_environment.ipynb", "notebooks/07_manual_agent.ipynb")
    assert ignored.returncode == 0, ".gitignore must cover the notebooks' .ipynb copies"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_script_is_in_the_form_jupytext_saves(script):
    """Saving in JupyterLab rewrites the .py with jupytext: a committed .py in another form would
    show as modified after a plain open-and-save."""
    text = script.read_text()
    config = load_jupytext_config(str(NOTEBOOKS))  # notebooks/jupytext.toml, as JupyterLab rooted there reads it
    assert config is not None and "ipynb,py:percent" in config.formats, "the jupytext pairing is not configured"
    assert jupytext.writes(jupytext.reads(text, fmt="py:percent"), fmt="py:percent", config=config) == text, (
        f"{script.name} is not in jupytext's own form: run `make notebooks` and commit the .py")


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_parameters_cell_for_papermill(script, tmp_path):
    nb = jupytext.read(script)
    tagged = [c for c in nb.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(tagged) == 1, f"{script.stem} needs exactly one cell tagged 'parameters'"
    params = pm.inspect_notebook(str(write_ipynb(script, tmp_path)))
    assert {"preset", "overrides", "run_dir"} <= set(params), f"{script.stem} parameters: {sorted(params)}"
    assert nb.metadata["kernelspec"]["name"] == "esd-kit", f"{script.stem} must start the kit's kernel"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_markdown_uses_only_mathjax_safe_macros(script):
    """JupyterLab's MathJax has no \\bm (it renders as a red error): bold symbols are \\boldsymbol."""
    text = script.read_text()
    assert "\\bm " not in text and "\\bm{" not in text, f"{script.stem}: use \\boldsymbol instead of \\bm"


def test_notebook_code_lines_fit_a_notebook_column():
    """Code cells are read in JupyterLab's column: no line of one is longer than MAX_CODE_LINE
    (markdown cells are left out: they wrap on their own and may hold long equations)."""
    long = [f"{script.name}:{c}:{i} ({len(line)})"
            for script in SCRIPTS
            for c, cell in enumerate(jupytext.read(script).cells, 1) if cell.cell_type == "code"
            for i, line in enumerate(cell.source.splitlines(), 1) if len(line) > MAX_CODE_LINE]
    assert SCRIPTS and not long, (f"code lines over {MAX_CODE_LINE} characters (file:cell:line (length), "
                                  "counted from 1); wrap them by hand:\n" + "\n".join(long))
