"""Issue 36, "Nothing silently wrong, third round": each fault case, reproduced, and what the kit does now."""
import dataclasses
import http.server
import importlib.util
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from esd_lib.agent.demonstrations import make_demonstrations
from esd_lib.agent.episodes import all_starts
from esd_lib.config import DemoConfig, load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.trained import TrainedMismatch
from esd_lib.pipeline import checkpoint_dir, load_method_policy
from esd_lib.reproduce import NotebookFailed, check_outputs, record_config
from esd_lib.train.il import train_il

from worlds import interruptible

TINY = ["policy.image_size=16", "policy.hidden=64", "il.epochs=2", "il.batch_trajectories=20", "il.val_every=100",
        "il.device=cpu"]


@pytest.fixture(scope="module")
def il_run(stand_in_pair, tmp_path_factory):
    """A run folder whose IL (RGB) and IL (RGB+Segm.) seed 0 were trained for 2 epochs with the TINY settings."""
    run_dir = tmp_path_factory.mktemp("run")
    config = load_config("quick", TINY)
    demos = make_demonstrations(stand_in_pair, DemoConfig(per_room=40, seed=0))
    for method, variant in (("IL (RGB)", "rgb"), ("IL (RGB+Segm.)", "rgb+segm")):
        train_il(stand_in_pair, demos, stand_in_pair, all_starts(stand_in_pair, "train")[::16],
                 dataclasses.replace(config.il, seed=0, progress=False), checkpoint_dir(run_dir, method, 0),
                 dataclasses.replace(config.policy, variant=variant))
    return run_dir


# ------------------------------------------------------------------ 1, 2: results only from their checkpoints
def test_1_a_checkpoint_of_other_settings_is_refused_naming_the_keys(il_run):
    assert load_method_policy(il_run, "IL (RGB)", 0, load_config("quick", TINY)).config.variant == "rgb"
    other = load_config("quick", [*TINY, "il.epochs=1", "il.lr=0.5"])
    with pytest.raises(TrainedMismatch, match=r"il\.lr \(checkpoint 0\.001, run 0\.5\); il\.epochs \(checkpoint 2, "
                                              r"run 1\).*rerun notebook 04"):
        load_method_policy(il_run, "IL (RGB)", 0, other)
    with pytest.raises(TrainedMismatch, match=r"policy\.hidden \(checkpoint 64, run 32\)"):
        load_method_policy(il_run, "IL (RGB)", 0, load_config("quick", [*TINY, "policy.hidden=32"]))


def test_2_an_unfinished_run_is_refused_never_tabled(il_run):
    longer = load_config("quick", [*TINY, "il.epochs=3"])  # the folder holds epoch 2 of 3: killed before the end
    with pytest.raises(TrainedMismatch, match=r"last\.pt holds 2 of the 3 epochs of 'IL \(RGB\)' seed 0: its training "
                                              r"did not finish; rerun notebook 04 to resume it"):
        load_method_policy(il_run, "IL (RGB)", 0, longer)
    last = checkpoint_dir(il_run, "IL (RGB)", 0) / "last.pt"
    saved = last.read_bytes()
    last.unlink()
    try:
        with pytest.raises(TrainedMismatch, match="last.pt is missing, so whether 'IL \\(RGB\\)' seed 0 finished"):
            load_method_policy(il_run, "IL (RGB)", 0, load_config("quick", TINY))
    finally:
        last.write_bytes(saved)


def test_extra_notebook_05_never_fine_tunes_an_unfinished_il_run(il_run):
    from esd_lib.pipeline import rl_jobs

    jobs = rl_jobs(load_config("quick", [*TINY, "seeds=0"]), il_run)
    assert {j.init for j in jobs if j.init} == {str(checkpoint_dir(il_run, "IL (RGB+Segm.)", 0) / "best.pt")}
    with pytest.raises(TrainedMismatch, match=r"holds 2 of the 3 epochs of 'IL \(RGB\+Segm\.\)'"):
        rl_jobs(load_config("quick", [*TINY, "seeds=0", "il.epochs=3"]), il_run)  # before: started from epoch 2


def test_1_a_refused_run_leaves_the_record_of_the_run_whose_numbers_the_folder_holds(tmp_path, capsys):
    table = [Path("06_results_table.py")]
    first = {"preset": "quick", "overrides": [], "config": load_config("quick").to_dict()}
    record_config(tmp_path, first, table)
    (tmp_path / "results.json").write_text("{}")
    # reproduce writes config.json only after the series ran: a refused `--only 06 --set il.lr=0.5` never gets here
    assert json.loads((tmp_path / "config.json").read_text()) == json.loads(json.dumps(first))
    record_config(tmp_path, first, [Path("04_imitation_learning.py")])  # the same settings: the table stays
    assert (tmp_path / "results.json").exists()
    retrained = {"preset": "quick", "overrides": ["il.lr=0.5"], "config": load_config("quick", ["il.lr=0.5"]).to_dict()}
    record_config(tmp_path, retrained, [Path("04_imitation_learning.py")])  # 04 retrained; the table is not remade
    assert json.loads((tmp_path / "config.json").read_text()) == json.loads(json.dumps(retrained))
    assert not (tmp_path / "results.json").exists()
    assert "removed results.json: made with other settings than this run's (il.lr)" in capsys.readouterr().out


# ------------------------------------------------------------------ 8: what is missing, which notebook makes it
def test_8_only_02_is_not_a_failure_of_00_and_a_missing_key_names_its_notebook(tmp_path, capsys):
    (tmp_path / "perception.json").write_text(json.dumps({"score": {}}))
    check_outputs(tmp_path, [Path("02_viewpoint_scoring.py")])
    assert "has no 'segmentation' yet; notebook 00 writes it" in capsys.readouterr().out
    (tmp_path / "perception.json").write_text(json.dumps({"segmentation": {}}))
    with pytest.raises(NotebookFailed, match="notebook 02 ran but .*perception.json lacks 'score', which it writes"):
        check_outputs(tmp_path, [Path("02_viewpoint_scoring.py")])
    (tmp_path / "perception.json").write_text("{not json")
    with pytest.raises(NotebookFailed, match="perception.json is not valid JSON"):
        check_outputs(tmp_path, [Path("00_environment.py")])


# ----------------------------------------------------------------------------- 3: the word vectors carry a checksum
@pytest.fixture
def vectors_copy(tmp_path):
    """A copy of the shipped vectors and their checksums in ``tmp_path/vectors``."""
    from esd_lib.scoring import vectors

    copy = tmp_path / "vectors"
    copy.mkdir()
    for p in (*vectors.default_paths(), vectors.DEFAULT_DIR / vectors.CHECKSUMS):
        (copy / p.name).write_bytes(p.read_bytes())
    return copy


def _swap_first_lines(text: bytes) -> bytes:
    lines = text.split(b"\n")
    return b"\n".join([lines[1], lines[0], *lines[2:]])


@pytest.mark.parametrize("damage", ["swap", "duplicate", "truncate"])
def test_3_a_damaged_word_list_or_matrix_is_refused_by_its_checksum(vectors_copy, damage):
    from esd_lib.scoring import vectors

    npy, txt = vectors.default_paths(vectors_copy)
    if damage == "truncate":
        npy.write_bytes(npy.read_bytes()[:1000])
    else:
        text = txt.read_bytes()
        txt.write_bytes(_swap_first_lines(text) if damage == "swap" else text.replace(b"\nsofa\n", b"\nthe\n", 1))
    bad = npy if damage == "truncate" else txt
    with pytest.raises(vectors.VectorsError, match=rf"{bad.name} is damaged or changed: .*tools/make_vectors\.py"):
        vectors.load_shipped(vectors_copy)


@pytest.mark.parametrize("damage", ["duplicate", "garbage npy", "not utf-8"])
def test_3_files_unreadable_even_with_matching_checksums_get_one_error_naming_them(vectors_copy, damage):
    from esd_lib.scoring import vectors

    npy, txt = vectors.default_paths(vectors_copy)
    if damage == "duplicate":
        txt.write_bytes(txt.read_bytes().replace(b"\nsofa\n", b"\nthe\n", 1))
    elif damage == "garbage npy":
        npy.write_bytes(b"\x93NUMPY garbage" * 100)
    else:
        txt.write_bytes(b"\xff\xfe" + txt.read_bytes())
    vectors.write_checksums(vectors_copy)  # as if the tool had written them
    message = {"duplicate": "word 'the' is given twice", "garbage npy": f"{npy.name} cannot be read",
               "not utf-8": rf"{txt.name} cannot be read \(UnicodeDecodeError"}[damage]
    with pytest.raises(vectors.VectorsError, match=rf"{message}.*tools/make_vectors\.py"):
        vectors.load_shipped(vectors_copy)
    assert vectors.load_shipped(vectors.DEFAULT_DIR).vectors.shape == (30143, 50)  # the shipped files pass


# ----------------------------------------------------------------------------- 4: no NaN or raw KeyError in the README
def _readme_results():
    spec = importlib.util.spec_from_file_location("readme_results", REPO / "tools" / "readme_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def table_run(tmp_path):
    """A run folder with a complete table: the committed quick one, plus the rows it may predate."""
    tool, source = _readme_results(), REPO / "data" / "results" / "quick-captioner"
    results = json.loads((source / "results.json").read_text())
    meta = json.loads((source / "results_meta.json").read_text())
    results[tool.KIT] = dict(results["IL (RGB+Segm.)"])
    results.setdefault("Look around, then probe", dict(results["Look around"]))  # a row of issue 34
    template = next(c for c in meta["comparisons"])
    have = {(c["better"], c["worse"]) for c in meta["comparisons"]}
    meta["comparisons"] += [{**template, "better": m, "worse": y} for m in (*results, tool.KIT)
                            if m in tool.LEARNED_METHODS for y in tool.YARDSTICKS if (m, y) not in have]
    (tmp_path / "results.json").write_text(json.dumps(results))
    (tmp_path / "results_meta.json").write_text(json.dumps(meta))
    return tool, tmp_path, results


def test_4_readme_results_refuses_nan_and_missing_rows_naming_the_row(table_run):
    tool, run, results = table_run
    assert "### Results table, quick preset" in tool.quick_section(run)
    results[tool.KIT]["NoS"] = float("nan")
    (run / "results.json").write_text(json.dumps(results))
    with pytest.raises(SystemExit, match=r"row 'Learned \(kit recipe\)' holds NaN, infinite or non-numbers in \['NoS'"):
        tool.quick_section(run)
    del results["Look around"]
    (run / "results.json").write_text(json.dumps(results))
    with pytest.raises(SystemExit, match=r"results.json has no row 'Look around': rerun notebook 06"):
        tool.quick_section(run)
    (run / "results_meta.json").unlink()
    with pytest.raises(SystemExit, match=r"results_meta.json is missing"):
        tool.quick_section(run)


# ----------------------------------------------------------------------------- 5: a scheduler that is not dask
@pytest.fixture
def web_server():
    """``tcp://127.0.0.1:PORT`` of a plain HTTP server (not dask) running in this process."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def test_5_a_server_that_is_not_dask_is_refused_within_the_timeout(web_server):
    import distributed

    from esd_lib.core.cluster import dask_client, probe_scheduler

    start = time.perf_counter()
    with pytest.raises(RuntimeError, match=r"cannot reach the dask scheduler at .* \(no dask handshake within 1 s"):
        with dask_client(web_server, connect_timeout=1.0):
            pass
    assert time.perf_counter() - start < 10  # it hung forever before
    cluster = distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp", dashboard_address=None,
                                       host="127.0.0.1")
    try:
        probe_scheduler(cluster.scheduler_address, 5.0)  # a real scheduler passes the probe
    finally:
        cluster.close()


def test_5_workers_with_scheduler_is_refused_in_one_line(tmp_path, capsys, monkeypatch):
    from esd_lib.__main__ import main

    monkeypatch.setattr("esd_lib.reproduce.reproduce", lambda *a, **k: pytest.fail("must not run"))
    argv = ["reproduce", "--no-meteor", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path)]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["[reproduce] error: --workers and --scheduler exclude each other: with --scheduler the jobs run "
                   "on that scheduler's workers (start more with `dask worker ADDRESS --nthreads 1`)"]


# ----------------------------------------------------------------------------- 7: a failed first reset
def test_7_a_failed_first_reset_leaves_esd_v0_resettable(small_worlds):
    import gymnasium as gym

    env = gym.make("ESD-v0", worlds=small_worlds)
    with pytest.raises(ValueError):
        env.reset(seed=-1)
    obs, info = env.reset(seed=0)
    action = int(np.flatnonzero(obs["action_mask"])[1])  # an available move, not STOP
    obs2, reward, terminated, truncated, info2 = env.step(action)
    assert info2["steps"] == 1 and not terminated and np.isfinite(reward)
    assert info2["viewpoint"] == small_worlds[[w.room_id for w in small_worlds].index(info["room_id"])].transitions[
        info["viewpoint"], action]


# ----------------------------------------------------------------------------- 9: the small ones
def test_9_a_blank_esd_cache_is_one_line_not_a_folder_named_by_a_space(tmp_path, capsys, monkeypatch):
    from esd_lib.__main__ import main
    from esd_lib.core.cache import CacheError, cache_root

    monkeypatch.setenv("ESD_CACHE", " ")
    with pytest.raises(CacheError, match=r"ESD_CACHE=' ' is blank: set it to a folder, or unset it"):
        cache_root()
    assert main(["reproduce", "--no-meteor", "--out", str(tmp_path / "run")]) == 1
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (REPO / " ").exists()


def test_9_random_bytes_are_not_called_pickled_objects(tmp_path):
    from esd_lib.core.checkpoints import CheckpointError, load_checkpoint

    noise = tmp_path / "best.pt"
    noise.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(CheckpointError, match=r"best.pt is not a torch checkpoint \(not a zip file\)") as err:
        load_checkpoint(noise)
    assert "pickled" not in str(err.value)


def test_9_a_full_disk_names_the_file_and_its_folder(tmp_path):
    import errno

    from esd_lib.core.cache import atomic_write

    def full(f):
        raise OSError(errno.ENOSPC, "No space left on device")  # what a write to a full disk raises: no file name

    target = tmp_path / "views" / "room.npz"
    with pytest.raises(OSError, match=rf"No space left on device writing {target} \(folder {target.parent}\)") as err:
        atomic_write(target, full)
    assert err.value.errno == errno.ENOSPC and list(target.parent.iterdir()) == []  # no temporary left


# ----------------------------------------------------------------------------- 6: one line on Ctrl-C, no orphans
STAND_IN = """import time, pathlib
from esd_lib.core.cluster import dask_client
with dask_client(None, 2) as client:  # as notebook 04's training jobs with --workers 2
    futures = client.map(time.sleep, [600, 600], pure=False)
    time.sleep(1)
    pathlib.Path({started!r}).write_text("running")
    client.gather(futures)
"""


@pytest.mark.parametrize("how", ["Ctrl-C", "SIGTERM"])
def test_6_an_interrupted_run_with_dask_workers_prints_one_line_and_leaves_no_process(tmp_path, how):
    import nbformat
    import psutil

    started = tmp_path / "started"
    notebook = tmp_path / "00_stand_in.ipynb"
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(STAND_IN.format(started=str(started)))]
    nbformat.write(nb, notebook)
    script = (  # the command line, with a series of one notebook whose cell waits on two dask workers
        "import sys; from pathlib import Path; import esd_lib.__main__ as cli; from esd_lib import reproduce as r\n"
        f"r.reproduce = lambda *a, **k: r.run_notebook(Path({str(notebook)!r}), Path({str(tmp_path)!r}), {{}}, "
        "r.ensure_kernel())\n"
        f"sys.argv = ['esd', 'reproduce', '--no-meteor', '--only', '00', '--out', {str(tmp_path / 'run')!r}]\n"
        "sys.exit(cli.main())\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, env={**os.environ, "ESD_CACHE": str(tmp_path / "cache")},
                            preexec_fn=interruptible)  # SIGINT as in a terminal, also in a background CI
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not started.exists() and proc.poll() is None:
        time.sleep(0.2)
    assert started.exists(), proc.communicate()[1].decode()[-2000:]
    processes = psutil.Process(proc.pid).children(recursive=True)  # the kernel and the dask processes
    if how == "Ctrl-C":
        os.killpg(proc.pid, signal.SIGINT)  # the terminal signals the whole foreground group
    else:
        proc.send_signal(signal.SIGTERM)  # a plain `kill` reaches the command only
    out, err = proc.communicate(timeout=90)
    assert proc.returncode == 130
    assert err.decode().strip().splitlines() == [
        "[reproduce] interrupted; finished work is kept and the next run resumes"], err.decode()[-3000:]
    assert "Traceback" not in out.decode()
    _, alive = psutil.wait_procs(processes, timeout=30)
    assert not alive


# ----------------------------------------------------------------------------- faults found beyond the nine
def test_extra_a_local_cluster_does_not_warn_when_port_8787_is_taken(recwarn):
    import socket

    from esd_lib.core.cluster import dask_client

    taken = socket.socket()
    try:
        taken.bind(("127.0.0.1", 8787))  # another run's scheduler, or anything else, on dask's default port
        taken.listen()
    except OSError:
        pass  # already taken by something else: the same situation
    try:
        with dask_client(None, 1) as client:
            assert client.submit(sum, [1, 2]).result() == 3
    finally:
        taken.close()
    assert not [w for w in recwarn if "already in use" in str(w.message)]


@pytest.mark.parametrize("writer", ["results", "history"])
def test_extra_results_and_histories_are_written_atomically(tmp_path, monkeypatch, writer):
    """A run killed while writing (here: just before the rename) keeps the old file whole."""
    from esd_lib.core import cache, fitting
    from esd_lib.evaluation.table import METHODS, write_results

    target = tmp_path / ("results.json" if writer == "results" else "history.json")
    target.write_text('{"old": 1}')

    def killed(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(fitting, "save_training", lambda *a, **k: None)  # only the history is written here
    monkeypatch.setattr(cache.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        if writer == "results":
            write_results({m: {"SoL": 0.5} for m in METHODS}, tmp_path)
        else:
            fitting.TrainingRun(tmp_path, {}, None, None).save(1, {"epoch": [1]}, 0.0, False)
    assert target.read_text() == '{"old": 1}' and sorted(p.name for p in tmp_path.iterdir()) == [target.name]


@pytest.mark.parametrize("argv", [["--seeds", "0", "--set", "seeds=1,2"], ["--no-meteor", "--set", "meteor=true"]])
def test_extra_an_option_and_a_set_of_the_same_setting_are_refused(argv, tmp_path, capsys, monkeypatch):
    from esd_lib.__main__ import main

    monkeypatch.setattr("esd_lib.reproduce.reproduce", lambda *a, **k: pytest.fail("must not run"))
    assert main(["reproduce", *argv, "--out", str(tmp_path)]) == 1  # before: the option won, silently
    assert re.fullmatch(r"\[reproduce\] error: --[a-z-]+ and --set [a-z]+=\.\.\. both set [a-z]+: give one of them\n",
                        capsys.readouterr().err)


def test_extra_a_mapped_array_whose_sidecar_is_not_a_dict_is_rebuilt(tmp_path):
    from esd_lib.core.mapped import get_or_build_mapped

    path, shape = tmp_path / "bank.npy", (3, 2)

    def parts():
        return [np.arange(6, dtype=np.uint8).reshape(3, 2)]

    get_or_build_mapped(path, "k", shape, parts)
    path.with_suffix(".json").write_text("[]")  # valid JSON, damaged sidecar: an AttributeError before
    with pytest.warns(UserWarning, match=r"bank.json is damaged"):
        again = get_or_build_mapped(path, "k", shape, parts)
    assert again.tolist() == [[0, 1], [2, 3], [4, 5]]


def test_readme_results_sections_live_where_the_tool_writes_them():
    """Each generated section is in the file ``SECTIONS`` names (the README or a docs page), and
    replacing one keeps the rest of the file, also when it is the file's last section."""
    tool = _readme_results()
    for heading, name in tool.SECTIONS.items():
        text = (REPO / name).read_text()
        assert re.search(rf"^{re.escape(heading)}", text, flags=re.M), f"{name} has no section {heading!r}"
    page = "# Page\n\n### A\n\nold a\n\n## B\n\nkept\n\n### C\n\nold c\n"
    page = tool.replace_section(page, "### A", "### A\n\nnew a\n", "page.md")
    page = tool.replace_section(page, "### C", "### C\n\nnew c\n", "page.md")
    assert page == "# Page\n\n### A\n\nnew a\n\n## B\n\nkept\n\n### C\n\nnew c\n"
    with pytest.raises(SystemExit, match=r"page.md has no section starting with '### D'"):
        tool.replace_section(page, "### D", "", "page.md")


def test_readme_timings_section_comes_from_timings_json_and_refuses_a_partial_series(tmp_path):
    """The README's measured times are formatted from a run's timings.json, never typed in; a run
    of some notebooks only is refused by name rather than quoted as the series."""
    from esd_lib.core.timings import write_timings
    from esd_lib.reproduce import notebook_series

    tool = _readme_results()
    names = [p.stem for p in notebook_series()]
    write_timings(tmp_path, {names[0]: 12.0}, "quick")
    with pytest.raises(SystemExit, match="holds 1 notebooks"):
        tool.timings_section(tmp_path)
    write_timings(tmp_path, {n: 60.0 + i for i, n in enumerate(names)}, "quick")
    text = tool.timings_section(tmp_path)
    total = sum(60.0 + i for i in range(len(names))) / 60
    assert text.startswith("### Measured times, quick preset") and f"the series took {total:.1f} min" in text
    assert f"{names[-1][:2]} {60 + len(names) - 1:.0f} s" in text
