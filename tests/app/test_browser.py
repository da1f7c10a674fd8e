"""A real browser: JupyterLab runs notebook 07 in headless Chromium (Playwright) and a click moves the agent.

Installs Debian's chromium when /usr/bin/chromium is missing (CI installs it beforehand in
.ci/run). The server serves a temporary copy of the notebook, so JupyterLab never writes
outputs or checkpoints into notebooks/; it is shut down in a ``finally`` even when the test
fails. The screenshot goes to ``$ESD_RUN_DIR/manual_agent.png`` (default runs/browser/).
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
NOTEBOOK = REPO / "notebooks" / "07_manual_agent.ipynb"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
SERVER_TIMEOUT_S = 90
RUN_ALL_TIMEOUT_S = 300  # the notebook loads 4 scored rooms and may train a tiny policy first
PASSED_MARK = "manual agent self-check passed"  # printed by the notebook's last cell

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


def drive_stepper_notebook(notebook: Path, screenshot: Path, tmp: Path) -> dict:
    """Open ``notebook`` in JupyterLab, run all cells, click a move; returns what was seen."""
    from playwright.sync_api import sync_playwright

    chromium = ensure_chromium()
    root = tmp / "notebooks"
    root.mkdir()
    shutil.copy(notebook, root / notebook.name)
    seen = {}
    with jupyter_lab(root, tmp) as (base, token, log_path), sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(chromium), args=CHROMIUM_ARGS)  # a fresh profile
        try:
            page = browser.new_page(viewport={"width": 1600, "height": 1100})
            page.set_default_timeout(60_000)
            page.goto(f"{base}/lab/tree/{notebook.name}?token={token}")
            page.wait_for_selector(".jp-NotebookPanel .jp-Cell", timeout=120_000)
            _accept_kernel(page)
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
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            stepper.evaluate("el => el.scrollIntoView({block: 'start'})")  # the whole app in the picture
            page.screenshot(path=str(screenshot))
            seen["screenshot"] = str(screenshot)
        except Exception:
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            try:  # whatever the page showed when it went wrong, for the person debugging
                page.screenshot(path=str(screenshot.with_name(screenshot.stem + "_failed.png")))
            except Exception:
                pass
            print(f"jupyter log ({log_path}):\n{log_path.read_text()[-3000:]}")
            raise
        finally:
            browser.close()
    return seen


def test_manual_agent_notebook_in_a_real_browser(tmp_path):
    from esd_lib.captions.corpus import DEFAULT_CAPTIONER

    if not DEFAULT_CAPTIONER.exists():
        pytest.fail(f"notebook 07 needs the shipped captioner {DEFAULT_CAPTIONER}")
    run_dir = Path(os.environ.get("ESD_RUN_DIR") or REPO / "runs" / "browser")
    seen = drive_stepper_notebook(NOTEBOOK, run_dir / "manual_agent.png", tmp_path)
    print(json.dumps(seen, indent=1))
    assert seen["step_before"] == "step 0", seen
    assert seen["step_after"] == "step 1", seen
    assert seen["src_after"] != seen["src_before"] and seen["image_after"] != seen["image_before"], seen
    assert "Traceback" not in seen["output"], seen["output"]
    assert Path(seen["screenshot"]).stat().st_size > 10_000
