"""JupyterLab started the way ``make lab`` starts it (no browser needed): saving writes the
committed ``.py``, and a saved notebook keeps its widgets' state.

``make lab`` runs ``jupyter lab --LabApp.app_settings_dir=$(CURDIR)/lab-settings notebooks/``:
the server's root is ``notebooks/``, and jupytext's contents manager (the server extension
JupyterLab loads) looks for its configuration only inside that root; ``lab-settings/`` holds the
kit's JupyterLab defaults. These tests read the command from the Makefile, build the same contents
manager on the same root, read the pairing it finds, save an edited notebook through it, and read
the widget manager's settings as JupyterLab's settings service computes them.
"""
from __future__ import annotations

import asyncio
import re
import shlex
import shutil
from pathlib import Path

import jupytext
import nbformat
from jupyter_core.paths import jupyter_path
from jupyter_server.serverapp import ServerApp
from jupyterlab.labapp import LabApp
from jupyterlab_server.settings_utils import get_settings
from jupytext.async_contentsmanager import build_async_jupytext_contents_manager_class

from esd_lib.reproduce import write_ipynb

REPO = Path(__file__).resolve().parents[2]
NOTEBOOK = "07_manual_agent"
WIDGETS_PLUGIN = "@jupyter-widgets/jupyterlab-manager:plugin"


def lab_arguments() -> list[str]:
    """The arguments ``make lab`` gives ``jupyter lab`` (``$(CURDIR)`` is the repository)."""
    recipe = re.search(r"^lab:.*\n((?:\t.*\n)+)", (REPO / "Makefile").read_text(), re.M)
    assert recipe, "the Makefile has no lab target"
    started = re.search(r"/jupyter lab (.*)$", recipe.group(1), re.M)
    assert started, f"the lab target starts no `jupyter lab`:\n{recipe.group(1)}"
    return shlex.split(started.group(1).replace("$(CURDIR)", str(REPO)))


def lab_root() -> Path:
    """The folder ``make lab`` gives JupyterLab as its root (the directory argument)."""
    folders = [a for a in lab_arguments() if not a.startswith("-")]
    assert len(folders) == 1, f"make lab names no one folder: {lab_arguments()}"
    return REPO / folders[0]


def lab_flags() -> list[str]:
    """The ``--Class.trait=value`` settings ``make lab`` gives ``jupyter lab``."""
    return [a for a in lab_arguments() if a.startswith("-")]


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


def widget_settings_seen_by_lab(tmp: Path) -> dict:
    """The widget manager's settings schema as JupyterLab's settings service serves it to the page
    (its defaults with the app settings' overrides applied), for Lab started as ``make lab`` starts it."""
    app = LabApp()
    app.parse_command_line(lab_flags())
    found, _ = get_settings(app.app_settings_dir, app.schemas_dir, str(tmp), schema_name=WIDGETS_PLUGIN,
                            labextensions_path=jupyter_path("labextensions"))
    return found


def test_lab_started_as_make_lab_saves_widget_state(tmp_path):
    """Without saved widget state a notebook reopened after a save shows "Error displaying widget:
    model not found" in place of notebook 07's app (and every progress bar)."""
    found = widget_settings_seen_by_lab(tmp_path)
    assert found["id"] == WIDGETS_PLUGIN, found
    assert found["schema"]["properties"]["saveState"]["default"] is True, found["schema"]
    assert found["settings"].get("saveState", True) is True, found["settings"]  # no user setting against it
