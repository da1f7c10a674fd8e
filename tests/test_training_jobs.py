"""Training jobs: the serial order and a dask cluster of worker processes give the same weights."""
import dataclasses

import pytest
import torch

from esd_lib.config import load_config
from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.pipeline import TrainingJob, il_jobs, run_training_jobs

TINY = ["train_per_category=1", "valtest_per_category=1", "render.size=16", "segmentation=oracle", "seeds=0",
        "demos.per_room=6", "il.epochs=2", "policy.image_size=16", "policy.hidden=16", "il.batch_trajectories=4",
        "il.progress=false", "lookahead.epochs=2", "lookahead.views_per_epoch=256",
        "lookahead.progress=false"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("ESD_CACHE", str(cache))  # worker processes inherit it
    yield load_config("quick", TINY)
    mp.undo()


def weights(job):
    state, meta = load_checkpoint(job.folder / "best.pt")
    return state["model"], meta["history"]


def test_parallel_jobs_give_the_weights_of_the_serial_order(tiny, tmp_path):
    serial = [TrainingJob(m, 0, tiny, str(tmp_path / "serial")) for m in ("IL (RGB)", "IL (Segm.)")]
    parallel = [TrainingJob(m, 0, tiny, str(tmp_path / "parallel")) for m in ("IL (RGB)", "IL (Segm.)")]
    out_serial = run_training_jobs(serial, workers=1)
    out_parallel = run_training_jobs(parallel, workers=2)
    assert [o["method"] for o in out_parallel] == ["IL (RGB)", "IL (Segm.)"]  # in the jobs' order
    for a, b in zip(serial, parallel):
        wa, ha = weights(a)
        wb, hb = weights(b)
        assert wa.keys() == wb.keys()
        for k in wa:
            assert torch.equal(wa[k], wb[k]), f"{a.method}: {k} differs between serial and parallel training"
        assert ha["train_loss"] == hb["train_loss"]
    # a finished job is resumed (loaded), not retrained: same history, seconds spent only loading
    again = run_training_jobs(serial[:1], workers=1)
    assert again[0]["history"]["train_loss"] == out_serial[0]["history"]["train_loss"]


def test_jobs_of_notebook_04_and_bad_worker_counts(tiny, tmp_path):
    jobs = il_jobs(tiny, tmp_path)
    assert [j.method for j in jobs] == ["IL (RGB)", "IL (Segm.)", "IL (RGB+Segm.)", "IL (RGB+oracle Segm.)",
                                        "Learned (kit recipe)"]
    assert jobs[0].folder == tmp_path / "checkpoints" / "il_rgb" / "seed0"
    with pytest.raises(ValueError, match="workers must be >= 1"):
        run_training_jobs(jobs, workers=0)


def test_kit_recipe_trains_as_a_job_and_never_ends_below_look_around(tiny, tmp_path):
    from esd_lib.agent.episodes import run_episodes
    from esd_lib.agent.lookahead import LookaheadPolicy
    from esd_lib.agent.yardsticks import LookAroundPolicy
    from esd_lib.evaluation.table import evaluation_starts
    from esd_lib.pipeline import load_method_policy, load_worlds

    job = TrainingJob("Learned (kit recipe)", 0, tiny, str(tmp_path))
    out = run_training_jobs([job], workers=1)[0]
    assert out["history"]["epoch"] == [1, 2] and (job.folder / "best.pt").exists()
    assert job.folder == tmp_path / "checkpoints" / "kit_lookahead" / "seed0"
    policy = load_method_policy(tmp_path, "Learned (kit recipe)", 0, tiny)
    assert isinstance(policy, LookaheadPolicy)
    worlds = load_worlds(tiny, "train")
    starts = evaluation_starts(worlds, "select")
    kit, around = run_episodes(policy, worlds, starts), run_episodes(LookAroundPolicy(), worlds, starts)
    assert (kit.sol >= around.sol - 1e-6).all()
    assert kit.nos.max() <= 10  # 7 turns, at most one step out and one back, STOP not counted


def test_segmenter_on_dask_workers_predicts_what_the_serial_loop_does(tiny, tmp_path, monkeypatch):
    import numpy as np

    from esd_lib.perception.segmentation import load_predicted_classes
    from esd_lib.pipeline import predict_segmentations
    from esd_lib.renders.views import views_file

    rooms = tiny.rooms("train")
    for workers, cache in ((1, tmp_path / "serial"), (2, tmp_path / "parallel")):
        monkeypatch.setenv("ESD_CACHE", str(cache))
        assert predict_segmentations(tiny, "train", workers=workers) == len(rooms)
        assert predict_segmentations(tiny, "train", workers=workers) == 0  # cached: nothing left to predict
    for rid in rooms:
        monkeypatch.setenv("ESD_CACHE", str(tmp_path / "serial"))
        serial = load_predicted_classes(views_file(rid, tiny.render))
        monkeypatch.setenv("ESD_CACHE", str(tmp_path / "parallel"))
        assert np.array_equal(serial, load_predicted_classes(views_file(rid, tiny.render))), rid
    with pytest.raises(ValueError, match="workers must be >= 1"):
        predict_segmentations(tiny, "train", workers=0)


def test_jobs_start_longest_first_and_record_where_they_ran(tiny, tmp_path):
    import json

    from esd_lib.core.timings import TRAINING_JOBS
    from esd_lib.pipeline import expected_seconds, rl_jobs

    quick = load_config("quick")
    il = {j.method: expected_seconds(j) for j in il_jobs(quick, tmp_path)}
    assert len({il[m] for m in il if m.startswith("IL")}) == 1 and min(il, key=il.get) == "Learned (kit recipe)"
    longer = {j.method: expected_seconds(j) for j in il_jobs(quick.replace(
        lookahead=dataclasses.replace(quick.lookahead, epochs=4 * quick.lookahead.epochs)), tmp_path)}
    assert longer["Learned (kit recipe)"] == pytest.approx(4 * il["Learned (kit recipe)"])
    assert max(longer, key=longer.get) == "Learned (kit recipe)"  # 8 epochs: it starts first
    rl = {j.method: expected_seconds(TrainingJob(j.method, 0, quick, str(tmp_path), quick.rl, j.init))
          for j in [TrainingJob("IL+RL (RGB+Segm.)", 0, quick, "", quick.rl, "il.pt"),
                    TrainingJob("RL (RGB+Segm.)", 0, quick, "", quick.rl)]}
    assert rl["RL (RGB+Segm.)"] > rl["IL+RL (RGB+Segm.)"] > 0
    assert callable(rl_jobs)
    run_training_jobs([TrainingJob("IL (RGB)", 0, tiny, str(tmp_path))], workers=1)
    record = json.loads((tmp_path / TRAINING_JOBS).read_text())
    assert record["IL (RGB) / seed 0"]["where"] == "kernel" and record["IL (RGB) / seed 0"]["seconds"] > 0


def test_a_process_loads_a_runs_train_worlds_once(tiny, monkeypatch):
    import esd_lib.pipeline as pipeline

    calls = []
    real = pipeline.load_worlds
    monkeypatch.setattr(pipeline, "_PROCESS_WORLDS", {})
    monkeypatch.setattr(pipeline, "load_worlds", lambda *a, **k: calls.append(k) or real(*a, **k))
    rgb, segm = (TrainingJob(m, 0, tiny, "") for m in ("IL (RGB)", "IL (RGB+oracle Segm.)"))
    first = pipeline.process_train_worlds(rgb)
    assert pipeline.process_train_worlds(rgb) is first  # the same objects: their lazy tables filled once
    assert pipeline.process_train_worlds(segm) is first  # tiny's own input is the oracle's: one list
    assert [w.segmentation_source for w in first] == ["oracle"] * len(first)
    assert len(calls) == 1
    other = TrainingJob("IL (RGB)", 0, tiny.replace(seeds=(1,)), "")  # another run's configuration
    pipeline.process_train_worlds(other)
    assert len(calls) == 2 and len(pipeline._PROCESS_WORLDS) == 1  # never two runs' worlds at once


def test_a_finished_job_says_it_was_reused(tiny, tmp_path):
    """A job run again once finished trains nothing: its result says "reused", not "(0 s)"."""
    from esd_lib.pipeline import job_time

    job = TrainingJob("IL (RGB)", 0, tiny, str(tmp_path))
    first = run_training_jobs([job], workers=1)[0]
    again = run_training_jobs([job], workers=1)[0]
    assert first["reused"] is False and job_time(first) == f"{first['seconds']:.0f} s", first
    assert again["reused"] is True and job_time(again) == "reused", again
    assert again["history"]["train_loss"] == first["history"]["train_loss"]
