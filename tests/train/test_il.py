"""Imitation learning: the loss falls, the policy beats Random, checkpoints round-trip and resume."""
import dataclasses
import json

import numpy as np
import pytest
import torch

from esd_lib.agent.actions import NUM_ACTIONS
from esd_lib.agent.demonstrations import make_demonstrations
from esd_lib.agent.episodes import all_starts, run_episodes
from esd_lib.agent.policy import START_ACTION, ObservationBank, load_policy
from esd_lib.config import DemoConfig, ILConfig, PolicyConfig
from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.train import il
from esd_lib.train.il import assert_beats_random, assert_loss_fell, train_il

TINY_NET = PolicyConfig(image_size=16, hidden=64)
TINY = ILConfig(epochs=12, batch_trajectories=20, lr=3e-3, val_every=100,
                progress=False, device="cpu")


@pytest.fixture(scope="module")
def worlds(stand_in_pair):
    return stand_in_pair


@pytest.fixture(scope="module")
def trained(worlds, tmp_path_factory):
    demos = make_demonstrations(worlds, DemoConfig(per_room=150, seed=0))
    run_dir = tmp_path_factory.mktemp("il")
    starts = all_starts(worlds, "train")[::8]
    net, history = train_il(worlds, demos, worlds, starts, TINY, run_dir, policy=TINY_NET)
    return net, history, run_dir


def test_make_batch_pads_and_shifts_actions(worlds):
    demos = make_demonstrations(worlds, DemoConfig(per_room=4))
    bank = ObservationBank(worlds, "rgb", 16)
    table = np.concatenate([w.transitions for w in worlds])
    batch = il.make_batch(demos, [0, 5, 2], bank, table)
    lengths = demos.lengths[[0, 5, 2]]
    assert batch["keys"].shape == (3, lengths.max()) and batch["mask"].shape == (3, lengths.max(), NUM_ACTIONS)
    np.testing.assert_array_equal(batch["valid"].sum(1), lengths)
    for row, i in enumerate([0, 5, 2]):
        views, acts = demos.trajectory(i)
        n = len(acts)
        np.testing.assert_array_equal(batch["targets"][row, :n], acts)
        assert (batch["targets"][row, n:] == il.IGNORE).all()
        np.testing.assert_array_equal(batch["prev"][row, :n], [START_ACTION, *acts[:-1]])
        assert batch["mask"][row, np.arange(n), acts].all(), "demonstrated actions are available"
        np.testing.assert_array_equal(batch["keys"][row, :n], bank.keys(demos.world_index[i], views))


def test_tiny_il_run_lowers_its_loss_and_beats_random(trained, worlds):
    net, history, _ = trained
    assert_loss_fell(history, ratio=0.7)
    assert history["epoch"] == list(range(1, 13)) and len(history["step_loss"]) == 12 * 15  # 285 kept trajectories / 20
    assert history["val_loss"][-1] is not None and history["val_SoL"][-1] is not None
    out = assert_beats_random(net, worlds, all_starts(worlds, "train"), T=40, margin=0.1)
    assert out["policy"]["stopped"] > 0.8


def test_checkpoints_round_trip_with_weights_only(trained, worlds):
    net, history, run_dir = trained
    for name in ("last.pt", "best.pt"):
        obj = torch.load(run_dir / name, weights_only=True)  # tensors and plain containers only
        assert "model" in obj and "meta" in obj
    obj, meta = load_checkpoint(run_dir / "last.pt")
    assert meta["epoch"] == 12 and meta["history"]["train_loss"] == pytest.approx(history["train_loss"])
    assert "optimizer" in obj and json.loads((run_dir / "history.json").read_text())["epoch"][-1] == 12
    back = load_policy(run_dir / "last.pt", device="cpu")
    starts = all_starts(worlds, "train")[::5]
    a, b = run_episodes(net, worlds, starts, T=10), run_episodes(back, worlds, starts, T=10)
    np.testing.assert_array_equal(a.viewpoints, b.viewpoints)
    torch.testing.assert_close(a.log_probs, b.log_probs)


def test_resume_continues_and_matches_an_uninterrupted_run(worlds, tmp_path, monkeypatch):
    demos = make_demonstrations(worlds, DemoConfig(per_room=20, seed=1))
    starts = all_starts(worlds, "train")[::40]
    cfg = ILConfig(epochs=3, batch_trajectories=10, progress=False, device="cpu")
    net_cfg = PolicyConfig(image_size=16, hidden=32)
    _, straight = train_il(worlds, demos, worlds, starts, cfg, tmp_path / "a", policy=net_cfg)
    _, part = train_il(worlds, demos, worlds, starts, dataclasses.replace(cfg, epochs=1), tmp_path / "b",
                       policy=net_cfg)
    assert part["epoch"] == [1]
    _, resumed = train_il(worlds, demos, worlds, starts, cfg, tmp_path / "b", policy=net_cfg)
    assert resumed["epoch"] == [1, 2, 3]
    assert resumed["step_loss"] == straight["step_loss"], "deterministic on CPU, resumed == uninterrupted"
    assert resumed["val_SoL"] == straight["val_SoL"]

    def no_training(*a, **k):
        raise AssertionError("a finished run must just load")

    monkeypatch.setattr(il, "batch_loss", no_training)
    net, again = train_il(worlds, demos, worlds, starts, cfg, tmp_path / "b", policy=net_cfg)
    assert again["step_loss"] == straight["step_loss"] and not net.training
    monkeypatch.undo()
    with pytest.warns(UserWarning, match="stale"):  # other inputs: the old checkpoint is replaced
        _, fresh = train_il(worlds, demos, worlds, starts, dataclasses.replace(cfg, lr=0.1), tmp_path / "b",
                            policy=net_cfg)
    assert fresh["epoch"] == list(range(1, cfg.epochs + 1))
    (tmp_path / "b" / "last.pt").write_bytes(b"truncated")
    with pytest.warns(UserWarning, match="not a torch checkpoint"):
        _, again = train_il(worlds, demos, worlds, starts, cfg, tmp_path / "b", policy=net_cfg)
    assert again["step_loss"] == straight["step_loss"], "a rebuilt run is the same run"
    best = tmp_path / "b" / "best.pt"
    best.write_bytes(best.read_bytes()[:100])  # a truncated best.pt beside an intact last.pt
    with pytest.warns(UserWarning, match=f"{best}.*cannot be read"):
        _, again = train_il(worlds, demos, worlds, starts, cfg, tmp_path / "b", policy=net_cfg)
    assert again["step_loss"] == straight["step_loss"] and load_checkpoint(best)
    # the thread count is part of the run key: another count never silently continues a run
    with pytest.warns(UserWarning, match=r"settings or inputs differ: config.threads"):
        train_il(worlds, demos, worlds, starts, dataclasses.replace(cfg, threads=2, epochs=1), tmp_path / "b",
                 policy=net_cfg)


def test_a_deleted_best_pt_is_named_and_retrained_never_replaced_by_last_pt(worlds, tmp_path):
    from esd_lib.pipeline import best_checkpoint, checkpoint_dir

    demos = make_demonstrations(worlds, DemoConfig(per_room=10, seed=2))
    starts = all_starts(worlds, "train")[::60]
    cfg = ILConfig(epochs=2, batch_trajectories=10, progress=False, device="cpu")
    net_cfg = PolicyConfig(image_size=16, hidden=16)
    method = "IL (RGB+Segm.)"
    folder = checkpoint_dir(tmp_path, method, 0)
    _, first = train_il(worlds, demos, worlds, starts, cfg, folder, policy=net_cfg)
    assert best_checkpoint(tmp_path, method, 0) == folder / "best.pt"
    (folder / "best.pt").unlink()
    with pytest.raises(FileNotFoundError, match=r"best.pt is missing, but .*last.pt records a best validation"):
        best_checkpoint(tmp_path, method, 0)
    with pytest.warns(UserWarning, match=r"best.pt is missing though last.pt records a best score"):
        _, again = train_il(worlds, demos, worlds, starts, cfg, folder, policy=net_cfg)  # retrained, not just loaded
    assert again["step_loss"] == first["step_loss"] and best_checkpoint(tmp_path, method, 0) == folder / "best.pt"
    # a run that never validated (no held-out demonstrations, no validation rooms) is its last.pt
    never = checkpoint_dir(tmp_path, method, 1)
    train_il(worlds, demos, [], np.zeros((0, 2), np.int64), dataclasses.replace(cfg, val_fraction=0.0), never,
             policy=net_cfg)
    assert not (never / "best.pt").exists() and best_checkpoint(tmp_path, method, 1) == never / "last.pt"


def test_a_longer_run_in_the_folder_is_replaced_by_the_shorter_one_asked_for(worlds, tmp_path):
    """Asking for fewer epochs than the folder holds trains that run afresh: the table never reports a
    model chosen among epochs its configuration does not have (quick's look-ahead went 8 -> 2)."""
    demos = make_demonstrations(worlds, DemoConfig(per_room=10, seed=3))
    starts = all_starts(worlds, "train")[::60]
    cfg = ILConfig(epochs=1, batch_trajectories=10, progress=False, device="cpu")
    net_cfg = PolicyConfig(image_size=16, hidden=16)
    _, short = train_il(worlds, demos, worlds, starts, cfg, tmp_path / "short", policy=net_cfg)
    train_il(worlds, demos, worlds, starts, dataclasses.replace(cfg, epochs=3), tmp_path / "long", policy=net_cfg)
    with pytest.warns(UserWarning, match="holds a run of 3 epochs, more than the 1 asked"):
        _, replaced = train_il(worlds, demos, worlds, starts, cfg, tmp_path / "long", policy=net_cfg)
    assert replaced["epoch"] == [1] and replaced["step_loss"] == short["step_loss"]
    a, b = (load_checkpoint(tmp_path / d / "best.pt")[0]["model"] for d in ("short", "long"))
    assert all(torch.equal(a[k], b[k]) for k in a), "the replacing run is the fresh 1-epoch run"
