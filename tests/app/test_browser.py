"""A real browser: JupyterLab runs notebook 07 in headless Chromium (Playwright), a click moves the
agent, and the app fits laptop-sized windows with the file browser open.

Installs Debian's chromium when /usr/bin/chromium is missing (CI installs it beforehand in
.ci/run). The server serves a temporary copy of the notebook, so JupyterLab never writes
outputs or checkpoints into notebooks/; it is shut down in a ``finally`` even when the test
fails. For each window size of :data:`WINDOWS` (the notebook is run once, then the window is
resized) the test measures the app's buttons and images and takes a screenshot,
``$ESD_RUN_DIR/manual_agent_<W>x<H>.png`` (default runs/browser/). The copy carries the kit's own
jupytext configuration, the file JupyterLab finds when rooted where ``make lab`` roots it, and the
test ends by editing a cell and saving: the edit must reach the ``.py``.
"""
from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from contextlib import contextmanager
from pathlib import Path

import pytest

pytestmark = pytest.mark.browser

REPO = Path(__file__).resolve().parents[2]
NOTEBOOK = REPO / "notebooks" / "07_manual_agent.py"  # the committed form; the .ipynb is made from it
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
SERVER_TIMEOUT_S = 90
RUN_ALL_TIMEOUT_S = 300  # the notebook loads 4 scored rooms and may train a tiny policy first
PASSED_MARK = "the app is back at its start, ready for you"  # printed by 07's "Driving the app from code"
WINDOWS = ((1280, 800), (1440, 900))  # laptop windows; JupyterLab's file browser stays open beside the notebook
MIN_VIEW_PX = 256  # the agent's 64 px view must be shown at least this large
MAX_APP_HEIGHT_PX = 660  # the whole app within a 1280x800 window below JupyterLab's bars

# JupyterLab settings for a clean, scriptable session: every cell attached to the DOM (the default
# content-visibility windowing may skip off-screen outputs), no autosave, no news pop-up.
LAB_SETTINGS = {
    "@jupyterlab/notebook-extension/tracker.jupyterlab-settings": {"windowingMode": "none"},
    "@jupyterlab/docmanager-extension/plugin.jupyterlab-settings": {"autosave": False},
    "@jupyterlab/apputils-extension/notification.jupyterlab-settings": {"fetchNews": "false",
                                                                        "checkForUpdates": False},
}


def ensure_chromium() -> Path:
    """/usr/bin/chromium, installed with apt-get when missing; skips only if that cannot work."""
    if CHROMIUM.exists():
        return CHROMIUM
    if shutil.which("apt-get") is None or os.geteuid() != 0:
        pytest.skip("chromium is missing and cannot be installed here (needs apt-get as root)")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    r = subprocess.run("apt-get update -qq && apt-get install -y -qq chromium", shell=True, env=env,
                       capture_output=True, text=True, timeout=1200)
    if r.returncode != 0 or not CHROMIUM.exists():
        pytest.skip(f"installing Debian's chromium failed (rc {r.returncode}): {r.stderr[-1500:]}")
    return CHROMIUM


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _descendants(pid: int) -> list:
    try:
        import psutil

        return psutil.Process(pid).children(recursive=True)
    except Exception:  # psutil missing or the process already gone
        return []


@contextmanager
def jupyter_lab(root_dir: Path, work: Path):
    """A JupyterLab server on a free port with a random token; yields (base url, token, log path)."""
    from test_lab_config import lab_flags

    from esd_lib.reproduce import ensure_kernel

    ensure_kernel()  # the notebook's kernelspec "esd-kit", pointing at this interpreter
    for name, value in LAB_SETTINGS.items():
        path = work / "settings" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(value))
    port, token = free_port(), secrets.token_hex(16)
    jupyter = Path(sys.executable).with_name("jupyter")
    cmd = [str(jupyter), "lab"] if jupyter.exists() else [sys.executable, "-m", "jupyterlab"]
    cmd += ["--no-browser", "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}",
            f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={root_dir}", "--ServerApp.port_retries=0"]
    cmd += lab_flags()  # the kit's JupyterLab settings, as `make lab` passes them
    if os.geteuid() == 0:  # CI and this machine run as root
        cmd.append("--allow-root")
    env = {**os.environ, "JUPYTERLAB_SETTINGS_DIR": str(work / "settings"),
           "JUPYTERLAB_WORKSPACES_DIR": str(work / "workspaces"), "JUPYTER_RUNTIME_DIR": str(work / "runtime")}
    log_path = work / "jupyter.log"
    base = f"http://127.0.0.1:{port}"
    with open(log_path, "wb") as log:
        # its own process group, so the whole server goes even when the test fails half-way
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=root_dir,
                                start_new_session=True)
    try:
        deadline = time.monotonic() + SERVER_TIMEOUT_S
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"jupyter lab exited with {proc.returncode}:\n{log_path.read_text()[-3000:]}")
            try:
                with urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                log = log_path.read_text()[-3000:]
                raise RuntimeError(f"jupyter lab did not answer in {SERVER_TIMEOUT_S} s:\n{log}")
            time.sleep(0.5)
        yield base, token, log_path
    finally:
        _shutdown(proc, base, token)


def _shutdown(proc: subprocess.Popen, base: str, token: str) -> None:
    """Ask the server to stop (it stops its kernels), then end its process group and any kernel left."""
    children = _descendants(proc.pid)  # kernels run in sessions of their own, outside the group
    try:
        req = urllib.request.Request(f"{base}/api/shutdown", method="POST",
                                     headers={"Authorization": f"token {token}"})
        urllib.request.urlopen(req, timeout=5).close()
        proc.wait(timeout=20)
    except Exception:
        pass
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
            proc.wait(timeout=wait)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
    for child in children:
        try:
            if child.is_running():
                child.kill()
        except Exception:
            pass


def _image_digest(page, selector: str) -> tuple[str, str]:
    """(src, sha256 of the bytes it points to) of an <img>: a widget's src is a blob: URL."""
    src = page.locator(selector).get_attribute("src")
    data = page.evaluate("""async (src) => {
        const buf = new Uint8Array(await (await fetch(src)).arrayBuffer());
        return Array.from(buf);
    }""", src)
    return src, hashlib.sha256(bytes(data)).hexdigest()


def _accept_kernel(page, timeout_s: float = 120) -> None:
    """Until the kernel is idle. JupyterLab may ask which kernel to start even though the notebook
    names "esd-kit"; its dialog preselects that kernel, so accept it."""
    dialog = page.locator(".jp-Dialog button.jp-mod-accept")
    idle = page.locator(".jp-Notebook-ExecutionIndicator[data-status='idle']")
    deadline, quiet_since = time.monotonic() + timeout_s, None
    while time.monotonic() < deadline:
        if dialog.count():
            dialog.first.click()
            quiet_since = None
        elif idle.count():
            quiet_since = quiet_since or time.monotonic()
            if time.monotonic() - quiet_since > 3:  # idle and no dialog for a while: ready
                return
        time.sleep(0.5)
    pytest.fail(f"the kernel of {NOTEBOOK.name} did not start in {timeout_s} s")


def _run_all_cells(page) -> None:
    """Run > Run All Cells in the menu bar, as a person would."""
    page.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
    page.locator(".lm-Menu-itemLabel", has_text="Run All Cells").first.click()


def _wait_for_notebook(page, timeout_s: float) -> None:
    """Until the last cell prints PASSED_MARK; fails early with the traceback of a failing cell."""
    deadline = time.monotonic() + timeout_s
    errors = page.locator(".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stderr'], "
                          ".jp-RenderedText[data-mime-type='application/vnd.jupyter.error']")
    done = page.locator(".jp-OutputArea-output", has_text=PASSED_MARK)  # not the cell's source
    while time.monotonic() < deadline:
        if done.count():
            return
        for i in range(errors.count()):
            text = errors.nth(i).inner_text()
            if "Traceback" in text or "Error" in text:
                pytest.fail(f"a cell of {NOTEBOOK.name} failed in JupyterLab:\n{text[-3000:]}")
        time.sleep(1)
    pytest.fail(f"{NOTEBOOK.name} did not finish in {timeout_s} s in JupyterLab")


def _open_file_browser(page) -> None:
    """Show JupyterLab's file browser in the left sidebar (a person's usual layout) if it is closed."""
    panel = page.locator("#filebrowser")
    if not panel.is_visible():
        page.locator(".jp-SideBar.jp-mod-left .lm-TabBar-tab[data-id='filebrowser']").click()
    page.wait_for_function("() => { const p = document.querySelector('#filebrowser');"
                           " return p && p.getBoundingClientRect().width > 100; }", timeout=10_000)


# Everything the layout checks need, measured in the page: the window, the notebook's visible
# right edge, every button of the app (box and whether its label overflows), the three images.
MEASURE_JS = """(app) => {
    const box = (el) => { const r = el.getBoundingClientRect();
                          return {left: r.left, right: r.right, width: r.width, height: r.height}; };
    const notebook = app.closest('.jp-WindowedPanel-outer, .jp-Notebook') || app;
    const image = (sel) => { const el = app.querySelector(sel);
        return el ? {...box(el), natural: el.naturalWidth, rendering: getComputedStyle(el).imageRendering} : null; };
    return {
        window: [window.innerWidth, window.innerHeight],
        visible_right: Math.min(window.innerWidth, notebook.getBoundingClientRect().right),
        file_browser: box(document.querySelector('#filebrowser')),
        app: {...box(app), scroll_width: app.scrollWidth, client_width: app.clientWidth},
        buttons: Array.from(app.querySelectorAll('button')).map((b) => ({
            text: b.innerText.trim(), classes: b.className, ...box(b),
            scroll_width: b.scrollWidth, client_width: b.clientWidth})),
        rgb: image('img.esd-rgb'), human: image('img.esd-human-view'), seg: image('img.esd-segmentation'),
        minimap: image('img.esd-minimap'),
    };
}"""


def measure_layout(page, stepper, width: int, height: int, screenshot: Path) -> dict:
    """Resize the window, let JupyterLab lay out again, measure the app and take a screenshot."""
    page.set_viewport_size({"width": width, "height": height})
    page.wait_for_timeout(1500)  # JupyterLab re-lays out its panels on resize
    _open_file_browser(page)
    stepper.evaluate("el => el.scrollIntoView({block: 'start'})")  # the app's top in the picture
    page.wait_for_timeout(500)
    seen = stepper.evaluate(MEASURE_JS)
    screenshot.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(screenshot))
    seen["screenshot"] = str(screenshot)
    return seen


def layout_problems(seen: dict) -> list[str]:
    """What a person would see wrong in a window: clipped or cut buttons, small or squashed images."""
    problems, right = [], seen["visible_right"]
    for b in seen["buttons"]:
        if b["width"] == 0:  # not rendered (e.g. no policy): nothing to see
            continue
        if b["right"] > right + 0.5 or b["left"] < 0:
            problems.append(f"button {b['text']!r} spans x = {b['left']:.0f}..{b['right']:.0f}, "
                            f"outside the visible 0..{right:.0f}")
        if b["scroll_width"] > b["client_width"]:
            problems.append(f"button {b['text']!r} cuts its label ({b['scroll_width']} > {b['client_width']} px)")
    moves = [b for b in seen["buttons"] if "esd-move" in b["classes"]]
    if len(moves) != 9:
        problems.append(f"{len(moves)} move buttons instead of 9")
    for name in ("rgb", "human", "seg"):
        img = seen[name]
        if img is None:
            problems.append(f"no {name} image")
            continue
        if img["width"] < MIN_VIEW_PX or abs(img["width"] - img["height"]) > 1:
            problems.append(f"{name} image shown {img['width']:.0f} x {img['height']:.0f} px, "
                            f"not square and >= {MIN_VIEW_PX}")
        if img["right"] > right + 0.5:
            problems.append(f"{name} image reaches x = {img['right']:.0f}, past the visible {right:.0f}")
    for name in ("rgb", "seg"):  # the upscaled 64 px images keep their pixels square and sharp
        if seen[name] and seen[name]["rendering"] != "pixelated":
            problems.append(f"{name} image-rendering is {seen[name]['rendering']!r}, not 'pixelated'")
    if seen["minimap"] and seen["minimap"]["right"] > right + 0.5:
        problems.append(f"the mini-map reaches x = {seen['minimap']['right']:.0f}, past the visible {right:.0f}")
    if seen["app"]["scroll_width"] > seen["app"]["client_width"] + 1:
        problems.append(f"the app overflows sideways ({seen['app']['scroll_width']} > "
                        f"{seen['app']['client_width']} px)")
    if seen["app"]["height"] > MAX_APP_HEIGHT_PX:
        problems.append(f"the app is {seen['app']['height']:.0f} px tall, more than {MAX_APP_HEIGHT_PX}: "
                        f"views, caption and controls are not on screen together")
    if seen["file_browser"]["width"] < 100:
        problems.append("the file browser is not open")
    return problems


def try_start_box_and_policy_episode(page, screenshot: Path) -> dict:
    """Type a bad start and press Reset, then let the policy play its episode; returns what showed:
    the start box's message and where it sits, every step label the browser drew, the summary."""
    seen = {}
    page.locator(".esd-start input").fill("abc")
    page.locator("button.esd-reset").click()
    note = page.locator(".esd-start-note")
    note.filter(has_text="enter a viewpoint").wait_for(timeout=30_000)
    seen["start_note"] = note.inner_text().strip()
    seen["start_note_right"] = note.evaluate("el => el.getBoundingClientRect().right")
    seen["start_note_visible_right"] = note.evaluate(
        "el => Math.min(window.innerWidth,"
        " el.closest('.jp-WindowedPanel-outer, .jp-Notebook').getBoundingClientRect().right)")
    # record every text the step label shows, to see the episode drawn step by step
    page.evaluate("""() => { window.esdSteps = [];
        const label = document.querySelector('.esd-step');
        new MutationObserver(() => window.esdSteps.push(label.innerText.trim()))
            .observe(label, {childList: true, subtree: true, characterData: true}); }""")
    page.locator("button.esd-policy-episode").click()
    page.locator(".esd-summary", has_text="episode over").wait_for(timeout=120_000)
    seen["step_labels"] = list(dict.fromkeys(page.evaluate("() => window.esdSteps")))
    seen["policy_log_items"] = page.locator(".esd-policy-log li").count()
    seen["start_note_after"] = note.inner_text().strip()
    summary = page.locator(".esd-summary")
    seen["summary"] = summary.inner_text().strip()
    summary.evaluate("el => el.scrollIntoView({block: 'center'})")
    page.wait_for_timeout(300)
    page.screenshot(path=str(screenshot))
    seen["policy_screenshot"] = str(screenshot)
    return seen


WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
EDIT_MARK = "An edit saved in JupyterLab."  # typed into the first markdown cell, then saved


def _is_dirty(page) -> bool:
    """Whether the notebook's tab shows unsaved changes."""
    return page.locator(".lm-DockPanel-tabBar .lm-TabBar-tab.lm-mod-current.jp-mod-dirty").count() > 0


def save_and_read_back(page, script: Path, ipynb: Path) -> dict:
    """File > Save after the run, as a person would; what reached the two files of the pair."""
    before = script.read_text()
    import nbformat

    seen = {"ipynb_metadata_before_save": nbformat.read(ipynb, as_version=4).metadata}
    page.keyboard.press("Control+s")
    page.wait_for_function("() => !document.querySelector('.lm-TabBar-tab.lm-mod-current.jp-mod-dirty')",
                           timeout=30_000)
    page.wait_for_timeout(1000)
    saved = nbformat.read(ipynb, as_version=4)
    return {**seen, "script_unchanged_by_save": script.read_text() == before,
            "saved_metadata_keys": sorted(saved.metadata),
            "saved_ipynb_outputs": sum(len(c.get("outputs", [])) for c in saved.cells if c.cell_type == "code"),
            "saved_widget_views": len(widget_views(saved)), "widget_models_not_saved": unsaved_widget_models(saved)}


def widget_views(nb) -> list[str]:
    """The model ids the widget outputs of ``nb`` display."""
    return [o["data"][WIDGET_VIEW]["model_id"] for c in nb.cells if c.cell_type == "code"
            for o in c.get("outputs", []) if WIDGET_VIEW in o.get("data", {})]


def unsaved_widget_models(nb) -> list[str]:
    """Model ids shown by an output but absent from the saved widget state: a reopened notebook
    shows "Error displaying widget: model not found" for each."""
    state = nb.metadata.get("widgets", {}).get("application/vnd.jupyter.widget-state+json", {}).get("state", {})
    return sorted(set(widget_views(nb)) - set(state))


def edit_and_save(page, script: Path) -> dict:
    """Type :data:`EDIT_MARK` at the end of the first markdown cell and press Ctrl+S, as a person
    editing the notebook would; what the committed .py holds afterwards."""
    cell = page.locator(".jp-MarkdownCell").first
    cell.scroll_into_view_if_needed()
    cell.dblclick()  # a rendered markdown cell opens its editor on a double click
    editor = cell.locator(".cm-content")
    editor.click()
    page.keyboard.press("Control+End")
    page.keyboard.type(f"\n\n{EDIT_MARK}")
    page.keyboard.press("Escape")
    page.keyboard.press("Control+s")
    page.wait_for_function("() => !document.querySelector('.lm-TabBar-tab.lm-mod-current.jp-mod-dirty')",
                           timeout=30_000)
    page.wait_for_timeout(1000)
    return {"script_after_edit": script.read_text()}


def drive_stepper_notebook(notebook: Path, screenshots: Path, tmp: Path) -> dict:
    """Open ``notebook`` in JupyterLab, run all cells, click a move, then measure the app in each
    window of :data:`WINDOWS` (screenshots into the folder ``screenshots``); returns what was seen."""
    from playwright.sync_api import sync_playwright

    chromium = ensure_chromium()
    from test_lab_config import lab_root, pairing_seen_by_lab

    from esd_lib.reproduce import write_ipynb

    root = tmp / "notebooks"
    root.mkdir()
    # the layout of a checkout as `make lab` serves it: the committed .py, the kit's own jupytext
    # configuration (the file JupyterLab rooted where `make lab` roots it finds), the .ipynb
    config_file, _ = pairing_seen_by_lab(lab_root(), f"{notebook.stem}.ipynb")
    assert config_file is not None, f"JupyterLab rooted at {lab_root()} finds no jupytext configuration"
    (root / config_file).parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(lab_root() / config_file, root / config_file)
    shutil.copy(notebook, root / notebook.name)
    ipynb = write_ipynb(notebook, root)
    seen = {"windows": {}}
    screenshots.mkdir(parents=True, exist_ok=True)
    with jupyter_lab(root, tmp) as (base, token, log_path), sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(chromium), args=CHROMIUM_ARGS)  # a fresh profile
        try:
            width, height = WINDOWS[-1]
            page = browser.new_page(viewport={"width": width, "height": height})
            page.set_default_timeout(60_000)
            page.goto(f"{base}/lab/tree/{ipynb.name}?token={token}")
            page.wait_for_selector(".jp-NotebookPanel .jp-Cell", timeout=120_000)
            _accept_kernel(page)
            _open_file_browser(page)
            seen["dirty_after_open"] = _is_dirty(page)
            _run_all_cells(page)
            _wait_for_notebook(page, RUN_ALL_TIMEOUT_S)

            stepper = page.locator(".esd-stepper")
            stepper.scroll_into_view_if_needed()
            step_label = page.locator(".esd-step")
            seen["step_before"] = step_label.inner_text().strip()
            seen["src_before"], seen["image_before"] = _image_digest(page, "img.esd-rgb")
            button = page.locator("button.esd-move-forward:not([disabled])")
            if not button.count():  # facing a wall: any available move will do
                button = page.locator("button.esd-move:not(.esd-move-none):not([disabled])")
            seen["clicked"] = button.first.inner_text().strip()
            button.first.click()
            page.wait_for_function("(before) => document.querySelector('.esd-step').innerText.trim() !== before",
                                   arg=seen["step_before"], timeout=30_000)
            page.wait_for_function("(before) => document.querySelector('img.esd-rgb').src !== before",
                                   arg=seen["src_before"], timeout=30_000)
            seen["step_after"] = step_label.inner_text().strip()
            seen["src_after"], seen["image_after"] = _image_digest(page, "img.esd-rgb")
            seen["output"] = page.locator(".esd-output").inner_text()
            for width, height in WINDOWS:
                shot = screenshots / f"manual_agent_{width}x{height}.png"
                seen["windows"][f"{width}x{height}"] = measure_layout(page, stepper, width, height, shot)
            seen.update(try_start_box_and_policy_episode(page, screenshots / "manual_agent_policy_episode.png"))
            seen.update(save_and_read_back(page, root / notebook.name, ipynb))
            seen.update(edit_and_save(page, root / notebook.name))
        except Exception:
            try:  # whatever the page showed when it went wrong, for the person debugging
                page.screenshot(path=str(screenshots / "manual_agent_failed.png"))
            except Exception:
                pass
            print(f"jupyter log ({log_path}):\n{log_path.read_text()[-3000:]}")
            raise
        finally:
            browser.close()
    return seen


def summarise(window: dict) -> dict:
    """The measurements worth printing: sizes of the images and the widest button's right edge."""
    moves = [b for b in window["buttons"] if "esd-move" in b["classes"]]
    return {"window": window["window"], "visible_right": round(window["visible_right"]),
            "file_browser_width": round(window["file_browser"]["width"]),
            "app_width": round(window["app"]["width"]),
            "move_buttons_right": round(max(b["right"] for b in moves)) if moves else None,
            "buttons_right": round(max(b["right"] for b in window["buttons"] if b["width"])),
            **{k: [round(window[k]["width"]), round(window[k]["height"])] for k in ("rgb", "human", "seg")
               if window[k]},
            "screenshot": window["screenshot"]}


def test_manual_agent_notebook_in_a_real_browser(tmp_path):
    from esd_lib.describers.show_and_tell import DEFAULT_CAPTIONER

    if not DEFAULT_CAPTIONER.exists():
        pytest.fail(f"notebook 07 needs the shipped captioner {DEFAULT_CAPTIONER}")
    run_dir = Path(os.environ.get("ESD_RUN_DIR") or REPO / "runs" / "browser")
    seen = drive_stepper_notebook(NOTEBOOK, run_dir, tmp_path)
    print(json.dumps({k: v for k, v in seen.items() if k not in ("windows", "script_after_edit")}, indent=1,
                     ensure_ascii=False))
    print(json.dumps({k: summarise(w) for k, w in seen["windows"].items()}, indent=1))
    assert seen["step_before"] == "step 0", seen
    assert seen["step_after"] == "step 1", seen
    assert seen["src_after"] != seen["src_before"] and seen["image_after"] != seen["image_before"], seen
    assert "Traceback" not in seen["output"], seen["output"]
    problems = {size: layout_problems(w) for size, w in seen["windows"].items()}
    assert set(problems) == {f"{w}x{h}" for w, h in WINDOWS}
    assert not any(problems.values()), json.dumps(problems, indent=1)
    for window in seen["windows"].values():
        assert Path(window["screenshot"]).stat().st_size > 10_000
    # the start box says what to type, beside Reset and inside the window; the next action clears it
    assert seen["start_note"].startswith("enter a viewpoint 0..") and "random start" in seen["start_note"], seen
    assert seen["start_note_right"] <= seen["start_note_visible_right"] + 0.5, seen
    assert seen["start_note_after"] == "", seen
    # "policy episode" draws every step (one step label per policy step) and lists every instruction
    assert seen["policy_log_items"] >= 1 and len(seen["step_labels"]) == seen["policy_log_items"], seen
    assert "episode over" in seen["summary"] and "The policy alone from the same start" in seen["summary"], seen
    # JupyterLab stays clean: opening does not mark the notebook modified, and saving after a run
    # leaves the committed .py as it was (the outputs go only to the git-ignored .ipynb)
    assert seen["dirty_after_open"] is False, seen
    assert seen["script_unchanged_by_save"], "saving in JupyterLab changed the committed .py"
    assert seen["saved_ipynb_outputs"] > 0, seen  # the save did happen, into the .ipynb
    # the saved .ipynb keeps its widgets' state: reopened, the app shows instead of "model not found"
    assert seen["saved_widget_views"] > 0 and seen["widget_models_not_saved"] == [], seen
    # an edited cell saved with Ctrl+S reaches the committed .py (the pairing works as `make lab` starts Lab)
    assert f"# {EDIT_MARK}" in seen.pop("script_after_edit"), "saving in JupyterLab did not write the .py"


# Every executed notebook of a run, as a student opens it: no MathJax error, and no figure shrunk
# so far that 8 pt text (11 px at matplotlib's 100 dpi) falls below 8 px on screen.
MIN_FIGURE_SCALE = 8 / 11
RENDER_JS = """() => {
    const panel = '.jp-NotebookPanel:not(.lm-mod-hidden) ';
    const images = Array.from(document.querySelectorAll(panel + '.jp-OutputArea-output img'));
    return {
        math: document.querySelectorAll(panel + 'mjx-container').length,
        math_errors: Array.from(document.querySelectorAll(panel + 'mjx-merror'))
            .map((e) => e.getAttribute('data-mjx-error') || e.textContent).slice(0, 5),
        figures: images.filter((i) => i.naturalWidth > 0)
            .map((i) => ({natural: i.naturalWidth, shown: i.clientWidth})),
    };
}"""


def open_executed_notebooks(folder: Path, tmp: Path, window=(1280, 800)) -> dict:
    """Open each executed notebook of ``folder`` in JupyterLab; what each shows (see RENDER_JS)."""
    from playwright.sync_api import sync_playwright

    chromium = ensure_chromium()
    root = tmp / "executed"
    root.mkdir()
    for nb in sorted(folder.glob("[0-9][0-9]_*.ipynb")):
        shutil.copy(nb, root / nb.name)
    seen = {}
    with jupyter_lab(root, tmp) as (base, token, _), sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(chromium), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": window[0], "height": window[1]})
            page.set_default_timeout(60_000)
            for nb in sorted(root.glob("*.ipynb")):
                page.goto(f"{base}/lab/tree/{nb.name}?reset&token={token}")  # reset: only this notebook open
                page.wait_for_selector(".jp-NotebookPanel:not(.lm-mod-hidden) .jp-Cell", state="attached",
                                       timeout=120_000)
                _open_file_browser(page)
                page.wait_for_timeout(4000)  # MathJax typesets after the cells are drawn
                seen[nb.stem] = page.evaluate(RENDER_JS)
        finally:
            browser.close()
    return seen


def test_executed_notebooks_show_no_mathjax_error_and_readable_figures(tmp_path):
    folder = Path(os.environ.get("ESD_EXECUTED_NOTEBOOKS") or REPO / "runs" / "quick" / "notebooks")
    if not any(folder.glob("[0-9][0-9]_*.ipynb")):
        pytest.skip(f"no executed notebooks in {folder}: run `make reproduce` first (CI does)")
    seen = open_executed_notebooks(folder, tmp_path)
    print(json.dumps({k: {"math": v["math"], "math_errors": v["math_errors"], "figures": len(v["figures"]),
                          "narrowest_scale": min((f["shown"] / f["natural"] for f in v["figures"]), default=None)}
                      for k, v in seen.items()}, indent=1))
    assert len(seen) >= 9, sorted(seen)
    assert sum(v["math"] for v in seen.values()) > 0, "no formula rendered at all: the check would be blind"
    errors = {k: v["math_errors"] for k, v in seen.items() if v["math_errors"]}
    assert not errors, f"MathJax errors: {errors}"
    small = {k: [f for f in v["figures"] if f["shown"] < MIN_FIGURE_SCALE * f["natural"]] for k, v in seen.items()}
    small = {k: v for k, v in small.items() if v}
    assert not small, f"figures shown below {MIN_FIGURE_SCALE:.2f} of their size (text under 8 px): {small}"
