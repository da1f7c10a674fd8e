"""The command line: one-line errors before any work, and killed runs that leave nothing behind."""
import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

from esd_lib.__main__ import main
from esd_lib.core import cache
from esd_lib.core.cache import remove_stale_temporaries
from esd_lib.evaluation import java

from worlds import interruptible


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_out_must_be_a_writable_folder(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert main(["reproduce", "--out", str(a_file)]) == 1
    assert "is a file, not a folder" in one_line_error(capsys)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        assert main(["reproduce", "--out", str(locked / "run")]) == 1
        assert "cannot be created" in one_line_error(capsys)
    finally:
        locked.chmod(0o700)


def test_cache_must_be_a_folder(tmp_path, capsys, monkeypatch):
    a_file = tmp_path / "cache"
    a_file.write_text("x")
    monkeypatch.setenv("ESD_CACHE", str(a_file))
    assert main(["build-views", "--preset", "quick"]) == 1
    assert "is a file, not a folder" in one_line_error(capsys)


def test_relative_cache_is_taken_from_the_repository_root(monkeypatch, tmp_path):
    from esd_lib.core.cache import REPO, cache_root

    monkeypatch.setenv("ESD_CACHE", "cache")
    monkeypatch.chdir(tmp_path)
    assert cache_root() == REPO / "cache"


def test_missing_java_fails_before_any_notebook_unless_no_meteor(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.setattr(java, "JAVA_PROBES", {})
    assert main(["reproduce", "--out", str(tmp_path / "run"), "--only", "06"]) == 1
    err = one_line_error(capsys)
    assert "Java was not found" in err and "--no-meteor" in err
    assert not (tmp_path / "run" / "notebooks").exists()


def test_only_and_seeds_are_checked(capsys):
    assert main(["reproduce", "--only", "99"]) == 1
    assert "--only 99 matches no notebook" in one_line_error(capsys)
    assert main(["reproduce", "--seeds", "0", "0"]) == 1
    assert "seeds must be distinct" in one_line_error(capsys)
    assert main(["reproduce", "--seeds", "-1"]) == 1
    assert "non-negative" in one_line_error(capsys)


def test_stale_temporaries_are_removed(tmp_path):
    (tmp_path / "views").mkdir()
    writer = subprocess.Popen([sys.executable, "-c", "pass"])  # a killed run's process: it has ended
    writer.wait()
    stale = tmp_path / "views" / f"FloorPlan1-64px-abc.npz.~{cache._HOST}~{writer.pid}~q1w2e3.tmp"
    stale.write_bytes(b"half a file")
    keep = tmp_path / "views" / "FloorPlan1-64px-abc.npz"
    keep.write_bytes(b"x")
    assert remove_stale_temporaries(tmp_path) == 1
    assert not stale.exists() and keep.exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_build_leaves_no_workers(tmp_path, sig):
    env = {**os.environ, "ESD_CACHE": str(tmp_path / "cache"), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "esd_lib", "build-views", "--preset", "paper",
                             "--set", "render.size=16"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + 120
    workers = []
    while time.monotonic() < deadline and len(workers) < 2:
        workers = [c for c in parent.children(recursive=True) if "python" in c.name().lower()]
        time.sleep(0.2)
    assert workers, "the build started no worker processes"
    time.sleep(1.0)
    proc.send_signal(sig)
    sent = time.monotonic()
    proc.wait(timeout=60)
    _, alive = psutil.wait_procs(workers, timeout=30)
    assert not alive, f"workers still running after {sig.name}: {[p.pid for p in alive]}"
    assert time.monotonic() - sent < 5, "workers end promptly, not after finishing their rooms"
    if sig == signal.SIGTERM:
        assert proc.returncode == 130 and b"interrupted" in proc.stderr.read()


@pytest.mark.parametrize("bad", ["0", "-2", "1.5", "two"])
def test_workers_must_be_a_positive_integer(bad, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["reproduce", "--workers", bad, "--only", "06"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--workers: must be an integer >= 1" in err and "Traceback" not in err


def test_more_workers_than_cores_warns_and_an_unreachable_scheduler_fails_first(tmp_path, capsys, monkeypatch):
    from esd_lib import __main__ as cli

    assert cli.check_workers(os.cpu_count() + 3, None) == os.cpu_count() + 3
    assert "more than this machine's" in capsys.readouterr().err
    assert cli.check_workers(None, None) == os.cpu_count()
    calls = []
    monkeypatch.setattr("esd_lib.reproduce.reproduce", lambda *a, **k: calls.append(a))
    assert main(["reproduce", "--no-meteor", "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "r")]) == 1
    assert "cannot reach the dask scheduler" in one_line_error(capsys) and not calls


def test_only_and_seeds_without_a_value_and_empty_paths_are_errors(capsys, tmp_path):
    for option in ("--only", "--seeds"):
        with pytest.raises(SystemExit) as exit_info:  # not "the whole series" / "the preset's seeds"
            main(["reproduce", option])
        assert exit_info.value.code == 2
        assert f"{option}: expected at least one argument" in capsys.readouterr().err
    assert main(["reproduce", "--only", "", "--no-meteor"]) == 1  # "" would match every notebook
    assert "--only needs notebook name prefixes" in one_line_error(capsys)
    assert main(["reproduce", "--out", "", "--no-meteor"]) == 1
    assert "--out is empty" in one_line_error(capsys)
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--scheduler", " ", "--no-meteor"]) == 1
    assert "--scheduler is empty" in one_line_error(capsys)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("argv", [["--debug", "reproduce", "--set", "il.epochs=0"],
                                  ["reproduce", "--set", "il.epochs=0", "--debug"],
                                  ["build-views", "--debug", "--set", "il.epochs=0"]])
def test_debug_shows_the_traceback_before_or_after_the_command(argv):
    from esd_lib.config import ConfigError

    with pytest.raises(ConfigError, match="il.epochs must be an integer >= 1"):
        main(argv)


def test_a_backend_that_is_missing_or_not_installed_fails_before_any_work(capsys, monkeypatch, tmp_path):
    from esd_lib.renders import views

    monkeypatch.setitem(sys.modules, "ai2thor", None)  # not installed
    monkeypatch.setattr(views, "build_views", lambda *a, **k: pytest.fail("no work may start"))
    monkeypatch.setenv("ESD_CACHE", str(tmp_path / "cache"))
    assert main(["build-views", "--set", "render.backend=ai2thor"]) == 1
    assert "AI2-THOR is not installed: pip install 'esd-kit[ai2thor]'" in one_line_error(capsys)
    assert main(["reproduce", "--no-meteor", "--out", str(tmp_path / "r"), "--set", "render.backend=ai2thor"]) == 1
    assert "AI2-THOR is not installed" in one_line_error(capsys) and not (tmp_path / "r").exists()
    assert main(["build-views", "--set", "render.backend=nosuch"]) == 1
    assert "unknown backend 'nosuch'" in one_line_error(capsys)


def test_ctrl_c_of_a_notebook_prints_one_line_not_the_kernels_traceback(tmp_path):
    import nbformat

    notebook = tmp_path / "00_sleep.ipynb"
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("import time\nprint('started', flush=True)\ntime.sleep(60)")]
    nbformat.write(nb, notebook)
    script = (  # the CLI, with a series of one notebook that sleeps
        "import sys; from pathlib import Path; import esd_lib.__main__ as cli; from esd_lib import reproduce as r\n"
        f"r.reproduce = lambda *a, **k: r.run_notebook(Path({str(notebook)!r}), Path({str(tmp_path)!r}), {{}}, "
        "r.ensure_kernel())\n"
        f"sys.exit(cli.main(['reproduce', '--no-meteor', '--only', '00', '--out', {str(tmp_path / 'run')!r}]))\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "ESD_CACHE": str(tmp_path / "cache")}, preexec_fn=interruptible)
    parent, deadline = psutil.Process(proc.pid), time.monotonic() + 120
    while time.monotonic() < deadline and not (tmp_path / "notebooks" / "00_sleep.kernel.log").exists():
        time.sleep(0.2)
    time.sleep(3.0)  # the kernel runs the cell
    kernels = parent.children(recursive=True)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err.decode().strip().splitlines() == [
        "[reproduce] interrupted; finished work is kept and the next run resumes"], err.decode()
    _, alive = psutil.wait_procs(kernels, timeout=30)
    assert not alive


@pytest.mark.parametrize("argv", [["--help"], ["reproduce", "--set", "score.lam=abc"],
                                  ["reproduce", "--set", "nosuch.key=1"], ["build-views", "--preset", "nosuch"]])
def test_bad_arguments_and_help_answer_before_torch_is_imported(argv):
    """The arguments and every --set are checked before torch, papermill or the library's stages are
    imported, so a typo is reported at once (issue 32: 5 s of CPU before)."""
    code = ("import sys\nfrom esd_lib.__main__ import main\ntry:\n    code = main(sys.argv[1:])\n"
            "except SystemExit as e:\n    code = e.code\n"
            "heavy = [m for m in ('torch', 'papermill', 'matplotlib', 'esd_lib.sim.render') if m in sys.modules]\n"
            "print('HEAVY', heavy)\nsys.exit(code)")
    done = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=60)
    assert done.returncode == (0 if argv == ["--help"] else (2 if "--preset" in argv else 1)), done.stderr
    assert "HEAVY []" in done.stdout, done.stdout
    if "--set" in argv:  # argparse's own errors (an unknown preset) come with its usage line
        assert done.stderr.count("\n") == 1, done.stderr


@pytest.mark.parametrize("argv", [["--help"], ["reproduce", "--help"], ["build-views", "--help"]])
def test_help_is_plain_text_and_names_the_preset_default(argv, capsys):
    """--help is read in a terminal: no reST markup (``--set``, :mod:`...`), and --preset says what
    it is and its default."""
    with pytest.raises(SystemExit) as done:
        main(argv)
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert "``" not in out and ":mod:" not in out, out
    if argv != ["--help"]:
        options = out.split("\noptions:", 1)[1]
        preset = " ".join(options.split("--preset {paper,quick}", 1)[1].split("--debug", 1)[0].split())
        assert "quick" in preset and "paper" in preset and "(default: quick)" in preset, preset
