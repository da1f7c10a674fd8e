"""Learned look-ahead: its targets, what the agent may read, where it ends, and its training run."""
import dataclasses

import numpy as np
import pytest

from esd_lib.agent.actions import STOP
from esd_lib.agent.episodes import run_episodes
from esd_lib.agent.lookahead import (
    FORWARD_THEN_TURN,
    LookaheadPolicy,
    look_ahead,
    lookahead_targets,
    predict_lookahead,
)
from esd_lib.agent.yardsticks import LookAroundPolicy, PlannedPolicy, Walk
from esd_lib.config import LookaheadConfig, PolicyConfig
from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.train.lookahead import load_lookahead, train_lookahead

from worlds import stand_in_world

TINY = LookaheadConfig(epochs=3, views_per_epoch=600, batch=64, progress=False)
TINY_NET = PolicyConfig(image_size=16)


@pytest.fixture(scope="module")
def worlds():
    return [stand_in_world("FloorPlan426", size=16), stand_in_world("FloorPlan427", size=16)]


@pytest.fixture(scope="module")
def starts(worlds):
    return evaluation_starts(worlds, "test")


def test_targets_are_the_scores_one_step_ahead(worlds):
    w = worlds[0]
    target, valid = lookahead_targets(w)
    assert target.shape == valid.shape == (w.num_viewpoints, 8)
    for v in range(0, w.num_viewpoints, 37):
        for h, a in enumerate(FORWARD_THEN_TURN):
            nxt = w.transitions[v, a]
            assert valid[v, h] == (nxt >= 0)
            if nxt >= 0:
                assert target[v, h] == pytest.approx(w.score[nxt])


class ReadLog:
    def __init__(self, values):
        self.values, self.reads = values, set()

    def __getitem__(self, v):
        self.reads.update(np.atleast_1d(np.asarray(v)).reshape(-1).tolist())
        return self.values[v]


def test_agent_reads_scores_only_of_views_it_stands_in_and_predictions_of_views_it_saw(worlds, starts):
    rng = np.random.default_rng(0)
    for w_idx, v in starts[::9]:
        world = worlds[w_idx]
        predicted = ReadLog(rng.random((world.num_viewpoints, 8)).astype(np.float32))
        logged = dataclasses.replace(world, score=ReadLog(world.score))
        actions = look_ahead(logged, int(v), predicted)
        walk, visited = Walk(world, int(v)), {int(v)}
        for a in actions[:-1]:
            walk.take(a)
            visited.add(walk.viewpoint)
        assert actions[-1] == STOP and STOP not in actions[:-1] and len(actions) - 1 <= 9
        assert logged.score.reads <= visited, "read the score of a view it never stood in"
        assert predicted.reads <= {v // 8 * 8 + h for h in range(8)}, "used predictions of views it never saw"


def test_agent_ends_at_the_best_view_it_saw_and_perfect_predictions_reach_the_best_step(worlds, starts):
    around = run_episodes(LookAroundPolicy(), worlds, starts)
    truth = {id(w): lookahead_targets(w)[0] for w in worlds}
    perfect = run_episodes(PlannedPolicy(lambda w, s: look_ahead(w, s, truth[id(w)]), "perfect"), worlds, starts)
    assert np.all(perfect.sol >= around.sol - 1e-7) and perfect.stopped.all() and perfect.nos.max() <= 9
    for i, (w_idx, v) in enumerate(starts):
        w = worlds[w_idx]
        seen = w.score[perfect.trajectory(i)]
        assert perfect.sol[i] == pytest.approx(seen.max())
        views = np.arange(v // 8 * 8, v // 8 * 8 + 8)
        ahead = w.transitions[np.ix_(views, FORWARD_THEN_TURN)]
        best_ahead = w.score[ahead[ahead >= 0]].max() if (ahead >= 0).any() else -np.inf
        assert perfect.sol[i] == pytest.approx(max(w.score[views].max(), best_ahead))
    assert perfect.sol.mean() > around.sol.mean()


def test_training_run_fits_resumes_and_its_agent_matches_the_plan(worlds, starts, tmp_path):
    train = [stand_in_world("FloorPlan410", size=16)]  # a training room (426, 427 are val/test rooms)
    select = evaluation_starts(train, "select")
    net, history = train_lookahead(train, train, select, TINY, run_dir=tmp_path, policy=TINY_NET)
    assert history["train_loss"][-1] < history["train_loss"][0], history["train_loss"]
    assert len(history["val_SoL/s_max"]) == TINY.epochs
    _, meta = load_checkpoint(tmp_path / "best.pt")  # weights_only: tensors and JSON metadata
    assert meta["lookahead_config"]["epochs"] == TINY.epochs
    again, history_again = train_lookahead(train, train, select, TINY, run_dir=tmp_path,
                                           policy=TINY_NET)  # finished: loads
    assert history_again == history
    loaded = load_lookahead(tmp_path / "best.pt")
    for a, b in zip(net.state_dict().values(), loaded.state_dict().values()):
        assert np.array_equal(a.numpy(), b.numpy())
    ep = run_episodes(LookaheadPolicy(loaded), worlds, starts)
    full = {id(w): predict_lookahead(loaded, w) for w in worlds}
    for i, (w_idx, v) in enumerate(starts[::11]):
        j = i * 11
        assert ep.actions[j][ep.step_mask[j]].tolist() == look_ahead(worlds[w_idx], int(v), full[id(worlds[w_idx])])
