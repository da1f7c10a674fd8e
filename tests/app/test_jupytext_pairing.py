"""Saving in JupyterLab writes the committed ``.py``, with JupyterLab started the way ``make lab``
starts it (no browser needed).

``make lab`` runs ``jupyter lab notebooks/``: the server's root is ``notebooks/``, and jupytext's
contents manager (the server extension JupyterLab loads) looks for its configuration only inside
that root. These tests build the same contents manager on the same root, read the pairing it
finds, and save an edited notebook through it.
"""
from __future__ import annotations

import asyncio
import re
import shutil
from pathlib import Path

import jupytext
import nbformat
from jupyter_server.serverapp import ServerApp
from jupytext.async_contentsmanager import build_async_jupytext_contents_manager_class

from esd_lib.reproduce import write_ipynb

REPO = Path(__file__).resolve().parents[2]
NOTEBOOK = "07_manual_agent"


def lab_root() -> Path:
    """The folder ``make lab`` gives JupyterLab: the directory argument of its ``jupyter lab``."""
    recipe = re.search(r"^lab:.*\n((?:\t.*\n)+)", (REPO / "Makefile").read_text(), re.M)
    assert recipe, "the Makefile has no lab target"
    started = re.search(r"jupyter lab (\S+)\s*$", recipe.group(1), re.M)
    assert started, f"the lab target starts no `jupyter lab <folder>`:\n{recipe.group(1)}"
    return REPO / started.group(1)


def lab_contents_manager(root: Path):
    """JupyterLab's contents manager as the jupytext server extension makes it: jupytext's class
    over the server's default (async) contents manager, rooted at ``root``."""
    base = ServerApp.contents_manager_class.default_value
    return build_async_jupytext_contents_manager_class(base)(root_dir=str(root))


def pairing_seen_by_lab(root: Path, notebook: str) -> tuple[str | None, object]:
    """(config file relative to ``root``, config) that Lab's contents manager uses for ``notebook``."""
    cm = lab_contents_manager(root)

    async def lookup():
        config = await cm.get_config(notebook)
        found = cm.cached_config.config_file  # an API path such as "/jupytext.toml", or None
        return (found.lstrip("/") if found else None), config

    return asyncio.run(lookup())


def test_lab_started_as_make_lab_finds_the_pairing():
    root = lab_root()
    assert root == REPO / "notebooks", root
    config_file, config = pairing_seen_by_lab(root, f"{NOTEBOOK}.ipynb")
    assert config_file is not None, f"JupyterLab rooted at {root} finds no jupytext configuration"
    assert (root / config_file).is_file(), config_file  # inside the root, not a user's global file
    assert "ipynb,py:percent" in config.formats, config.formats
    assert config.notebook_metadata_filter == "-all,kernelspec", config.notebook_metadata_filter


def save_edited_notebook(root: Path, name: str, marker: str) -> None:
    """Open ``name.ipynb`` through Lab's contents manager, append ``marker`` to its first markdown
    cell and save it, as Ctrl+S in JupyterLab does."""
    cm = lab_contents_manager(root)

    async def edit_and_save():
        model = await cm.get(f"{name}.ipynb", content=True)
        nb = nbformat.from_dict(model["content"])
        cell = next(c for c in nb.cells if c.cell_type == "markdown")
        cell.source += f"\n\n{marker}"
        await cm.save({"type": "notebook", "format": "json", "content": nb}, f"{name}.ipynb")

    asyncio.run(edit_and_save())


def test_saving_in_lab_writes_the_edit_into_the_committed_py(tmp_path):
    """A copy of the lab root (its jupytext configuration and one notebook's pair): an edit saved
    through Lab's contents manager reaches the .py, in the form the .py is committed in."""
    root = lab_root()
    config_file, _ = pairing_seen_by_lab(root, f"{NOTEBOOK}.ipynb")
    assert config_file is not None, f"JupyterLab rooted at {root} finds no jupytext configuration"
    copy = tmp_path / root.name
    (copy / config_file).parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(root / config_file, copy / config_file)
    shutil.copy(root / f"{NOTEBOOK}.py", copy / f"{NOTEBOOK}.py")
    write_ipynb(copy / f"{NOTEBOOK}.py", copy)  # as `make notebooks` does

    marker = "An edit saved in JupyterLab."
    save_edited_notebook(copy, NOTEBOOK, marker)
    saved = (copy / f"{NOTEBOOK}.py").read_text()
    assert f"# {marker}" in saved, "saving in JupyterLab did not write the edit into the .py"
    committed = (root / f"{NOTEBOOK}.py").read_text()
    assert saved.replace(f"\n#\n# {marker}", "") == committed, "the save changed more than the edit"
    assert jupytext.read(copy / f"{NOTEBOOK}.py").metadata.get("kernelspec", {}).get("name") == "esd-kit"
