"""Checks for the notebooks' exercises: ``check("04.2", answer, **context)`` prints right or not yet.

Every exercise of the notebook series (the numbered list under "Exercises" at the end of each
notebook) is registered here with a one-line hint and a judge. The judge computes the expected
answer from the library and the run's own data (the ``context`` the notebook passes: its worlds, its
policy, its results), never from a stored number, so a check stays right when the run changes.
A wrong answer, or one that raises, prints "not yet" with why and the hint; nothing here raises on
a student's answer, so a notebook with its placeholder answers (``answer = None``) still runs
headless. Worked solutions are in ``notebooks/solutions/``; ``tests/test_exercises.py`` runs each
through its check. The module is longer than most because it holds every exercise of the nine
notebooks, each small, in notebook order.

    from esd_lib.app.exercises import check, hint
    answer = None          # your answer
    check("06.4", answer, worlds=test_worlds, starts=starts["test"])
"""
from __future__ import annotations

import copy
import dataclasses
import tempfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from esd_lib.agent.demonstrations import make_demonstrations, room_demonstrations
from esd_lib.agent.episodes import Episodes, run_episodes
from esd_lib.agent.navigation import nav_graph
from esd_lib.agent.policy import ObservationBank, load_policy
from esd_lib.agent.yardsticks import look_around
from esd_lib.app.plots import best_per_position
from esd_lib.config import ScoreConfig, load_config
from esd_lib.core.runtime import seed_everything, torch_threads
from esd_lib.describers.dense import DenseDescriber
from esd_lib.describers.interface import Description
from esd_lib.describers.show_and_tell import caption_images
from esd_lib.evaluation.caption_metrics import ALL_METRICS
from esd_lib.evaluation.perception import MIN_VISIBLE_PIXELS, is_grounded
from esd_lib.lexicon import caption_nouns
from esd_lib.paper import T
from esd_lib.perception.segmentation import confusion_matrix, metrics_from_confusion
from esd_lib.scoring.matching import dense_weights, noun_terms, object_terms
from esd_lib.scoring.scored_views import rescore, score_description
from esd_lib.sim import CLASS_NAMES, Camera, load_room, render
from esd_lib.train.il import batch_logits, batch_loss
from esd_lib.train.rl import episode_returns, train_rl

__all__ = ["EXERCISES", "Exercise", "check", "hint", "judge"]


@dataclass(frozen=True)
class Exercise:
    """One exercise: ``judge(answer, **context) -> (right, why)``."""

    id: str
    asks: str
    hint: str
    judge: Callable[..., tuple[bool, str]]


EXERCISES: dict[str, Exercise] = {}


def exercise(eid: str, asks: str, hint_text: str):
    """Register the decorated judge as exercise ``eid``."""

    def register(fn):
        EXERCISES[eid] = Exercise(eid, asks, hint_text, fn)
        return fn

    return register


def hint(exercise_id: str) -> str:
    """The exercise's one-line hint."""
    return EXERCISES[exercise_id].hint


def judge(exercise_id: str, answer, **context) -> tuple[bool, str]:
    """(right, why) for ``answer``; never raises on a wrong or failing answer."""
    ex = EXERCISES.get(exercise_id)
    if ex is None:
        return False, f"there is no exercise {exercise_id!r} (known: {', '.join(sorted(EXERCISES))})"
    if answer is None:
        return False, "no answer yet: replace None with yours"
    try:
        return ex.judge(answer, **context)
    except Exception as e:  # a student's function may fail in any way: say how, do not stop the notebook
        return False, f"checking your answer raised {type(e).__name__}: {e}"


def check(exercise_id: str, answer, **context) -> None:
    """Print "right: ..." or "not yet: ..." (with the hint) for ``answer``."""
    ok, why = judge(exercise_id, answer, **context)
    if ok:
        print(f"{exercise_id} right: {why}")
    else:
        tip = EXERCISES[exercise_id].hint if exercise_id in EXERCISES else ""
        print(f"{exercise_id} not yet: {why}" + (f"\n     hint: {tip}" if tip else ""))


def _close(a, b, tol=1e-6) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and bool(np.allclose(a, b, atol=tol, rtol=tol))


def _num(x) -> float:
    return float(np.asarray(x, dtype=np.float64))


# --------------------------------------------------------------------------- 00 the environment


@exercise("00.1", "the number of viewpoints of a larger living room (FloorPlan220)",
          "load_room(room_id).reachable_positions() are the grid points; every one has 8 headings")
def _00_1(answer, room_id="FloorPlan220"):
    room = load_room(room_id)
    p, v = len(room.reachable_positions()), len(room.all_viewpoints())
    if int(answer) == v:
        return True, (f"{room_id} ({room.width:.2f} x {room.depth:.2f} m) has {p} reachable points, "
                      f"8 x {p} = {v} viewpoints")
    if int(answer) == p:
        return False, f"{answer} is the number of reachable points; how many headings does each have?"
    return False, f"{answer} is not the number of viewpoints of {room_id}"


def visible_classes(class_ids) -> set[str]:
    """Names of the classes with at least one pixel in any of the class maps."""
    return {CLASS_NAMES[c] for c in np.unique(np.asarray(class_ids))}


@exercise("00.2", "the classes seen with the 90° camera but not with a 60° one, from the same viewpoints",
          "render(room, viewpoints, size=64, camera=Camera(fov_deg=60)) (esd_lib.sim.Camera); compare the class maps")
def _00_2(answer, room, viewpoints, size=64):
    wide = visible_classes(render(room, viewpoints, size=size, camera=Camera(fov_deg=90))["class_ids"])
    narrow = visible_classes(render(room, viewpoints, size=size, camera=Camera(fov_deg=60))["class_ids"])
    lost = wide - narrow
    mine = set(answer)
    if mine == lost:
        return True, (f"at 60° {room.room_id}'s views lose {', '.join(sorted(lost)) or 'nothing'}; "
                      f"{len(narrow)} of {len(wide)} classes stay in view")
    return False, f"missing {sorted(lost - mine)}, not lost {sorted(mine - lost)}"


@exercise("00.3", "per-class IoU of the segmenter written out (pred, exact) -> {class name: IoU}",
          "IoU = TP / (TP + FP + FN) per class present in the exact map; pixels whose exact class is Void "
          "(id 0) count nowhere")
def _00_3(answer, predicted, exact):
    kit = metrics_from_confusion(confusion_matrix(predicted, exact))["per_class_IoU"]
    mine = {str(k): float(v) for k, v in dict(answer(predicted, exact)).items()}
    if set(mine) != set(kit):
        return False, f"classes differ: missing {sorted(set(kit) - set(mine))}, extra {sorted(set(mine) - set(kit))}"
    bad = [k for k in kit if abs(mine[k] - kit[k]) > 1e-6]
    if bad:
        return False, f"IoU differs from esd_lib.perception.segmentation for {bad[:5]}"
    worst = min(kit, key=kit.get)
    return True, f"same as the library for all {len(kit)} classes; the hardest here is {worst} ({kit[worst]:.2f})"


# --------------------------------------------------------------------------- 01 the captioner


@exercise("01.1", "the small run's CIDEr as a fraction of the shipped weights'",
          "table[name]['CIDEr'] for both rows of the table printed above")
def _01_1(answer, table):
    small = table["small run (this notebook)"]["CIDEr"]
    shipped = table["shipped weights"]["CIDEr"]
    ratio = small / shipped
    if abs(_num(answer) - ratio) < 0.01:
        return True, f"{small:.3f} / {shipped:.3f} = {ratio:.2f} of the shipped CIDEr after this many epochs"
    return False, f"{_num(answer):.3f} is not small / shipped CIDEr"


@exercise("01.2", "the beam-search captions of the given views",
          "caption_images(model, images, method='beam'); then count the object nouns (noun_terms) of each")
def _01_2(answer, model, images):
    beam = caption_images(model, images, method="beam")
    if list(answer) != beam:
        return False, "these are not the beam captions of the views (greedy ones?)"
    greedy = caption_images(model, images)
    nb = sum(len(noun_terms(c, ScoreConfig())) for c in beam)
    ng = sum(len(noun_terms(c, ScoreConfig())) for c in greedy)
    return True, (f"beam names {nb} object nouns over {len(beam)} views, greedy {ng}; "
                  f"{sum(b != g for b, g in zip(beam, greedy))} captions differ")


@exercise("01.3", "a sampling decoder sample_caption(model, image, temperature) (torch.multinomial)",
          "greedy_caption with word = torch.multinomial(F.softmax(logits / temperature, -1), 1); near temperature "
          "0 it must give the greedy caption")
def _01_3(answer, model, images, bare=None):
    greedy = caption_images(model, images)
    seed_everything(0)
    cold = [answer(model, im, 1e-4) for im in images]
    if cold != greedy:
        return False, "at temperature 1e-4 your sampler should give the greedy captions"
    bare = images if bare is None else bare
    seed_everything(0)
    hot = [answer(model, im, 1.0) for im in bare for _ in range(5)]
    if not all(isinstance(c, str) for c in hot):
        return False, "captions must be strings"
    named = np.mean([bool(noun_terms(c, ScoreConfig())) for c in hot])
    return True, f"near 0 it is greedy; at temperature 1, {named:.0%} of {len(hot)} sampled captions name an object"


# --------------------------------------------------------------------------- 02 the score


def _band(score, gamma=0.95):
    score = np.asarray(score)
    return np.flatnonzero(score >= gamma * score.max())


@exercise("02.1", "the mean band size over the val/test rooms with score.lam=5",
          "rescore(w.scores, dataclasses.replace(config.score, lam=5))['score'] per world, then count "
          "score >= 0.95 * max")
def _02_1(answer, worlds, score):
    five = dataclasses.replace(score, lam=5.0)
    sizes = [len(_band(rescore(w.scores, five)["score"])) for w in worlds]
    now = [len(_band(w.score)) for w in worlds]
    if abs(_num(answer) - np.mean(sizes)) < 1e-6:
        return True, (f"lam=5: {np.mean(sizes):.1f} band viewpoints per room against {np.mean(now):.1f} "
                      f"with lam={score.lam:g}")
    return False, (f"{_num(answer):.2f} is not the mean band size with lam=5 "
                   f"(lam={score.lam:g} gives {np.mean(now):.1f})")


@exercise("02.2", "the object terms of ['Sofa', 'Window', 'Door', 'Wall'] with score.structural=openings",
          "object_terms(labels, dataclasses.replace(config.score, structural='openings'))")
def _02_2(answer, score, labels=("Sofa", "Window", "Door", "Wall")):
    openings = object_terms(list(labels), dataclasses.replace(score, structural="openings"))
    default = object_terms(list(labels), score)
    if sorted(answer) == sorted(openings):
        extra = sorted(set(openings) - set(default))
        return True, (f"{openings}: {', '.join(extra) or 'nothing'} now count(s) as objects, so a view of a bare "
                      "window or door earns richness and can match a caption's 'window'")
    return False, f"{list(answer)} are not the terms under structural=openings"


@exercise("02.3", "a band viewpoint of the room whose caption names something not visible ('none' if none is)",
          "for v in world.targets(): is_grounded(caption, visible classes of class_ids[v], config.score); "
          "visible = at least MIN_VISIBLE_PIXELS pixels")
def _02_3(answer, world, class_ids, score):
    band = world.targets()

    def wrong(v):
        ids, n = np.unique(class_ids[v], return_counts=True)
        return not is_grounded(str(world.scores.captions[v]), frozenset(ids[n >= MIN_VISIBLE_PIXELS].tolist()), score)

    wrongs = [int(v) for v in band if wrong(v)]
    if isinstance(answer, str):
        if answer == "none" and not wrongs:
            return True, f"every band caption of {world.room_id} is grounded: try another room_index"
        return False, (f"{len(wrongs)} band viewpoint(s) of {world.room_id} have a wrong caption" if wrongs
                       else "answer a viewpoint index or 'none'")
    v = int(answer)
    if v not in band:
        return False, f"v{v} is not in the band of {world.room_id}"
    if v not in wrongs:
        return False, f"v{v}'s caption {str(world.scores.captions[v])!r} names only visible objects"
    objs, _ = world.scores.terms_of(v)
    return True, f"v{v}: caption {str(world.scores.captions[v])!r}; the detector saw {objs}"


@exercise("02.4", "the score of a viewpoint written out: score_of(world, v, config.score) = sim + lam |O| / N",
          "objs, nouns = world.scores.terms_of(v); sim = match(objs, nouns, V, normalise=score.normalise)"
          ".similarity; N = resolved_n(score)")
def _02_4(answer, world, score, views=None):
    views = range(0, world.num_viewpoints, max(1, world.num_viewpoints // 16)) if views is None else views
    bad = [v for v in views if abs(_num(answer(world, v, score)) - float(world.scores.score[v])) > 1e-5]
    if bad:
        v = bad[0]
        return False, f"v{v}: yours {_num(answer(world, v, score)):.4f}, the library's {world.scores.score[v]:.4f}"
    return True, f"equal to the library's score on {len(list(views))} viewpoints of {world.room_id}"


# --------------------------------------------------------------------------- 03 demonstrations


def turning_share(demos) -> float:
    """Share of demonstrations that turn before their last move."""
    return float(np.mean([any(a % 8 for a in demos.trajectory(i)[1][:-2]) for i in range(len(demos))]))


@exercise("03.1", "the share of keep-heading demonstrations that turn before their last move",
          "make_demonstrations(worlds, dataclasses.replace(config.demos, expert='keep-heading')); an action a "
          "turns when a % 8 != 0")
def _03_1(answer, worlds, demos):
    keep = turning_share(make_demonstrations(worlds, dataclasses.replace(demos, expert="keep-heading")))
    face = turning_share(make_demonstrations(worlds, dataclasses.replace(demos, expert="face-motion")))
    if abs(_num(answer) - keep) < 1e-6:
        return True, f"keep-heading: {keep:.0%} turn before their last move (face-motion: {face:.0%})"
    return False, f"{_num(answer):.3f} is not the keep-heading share"


@exercise("03.2", "the band size of every train room with gamma = 0.8",
          "w.targets(0.8) per world (the band [gamma s_max, s_max])")
def _03_2(answer, worlds, gamma=0.8):
    sizes = [len(w.targets(gamma)) for w in worlds]
    now = [len(w.targets()) for w in worlds]
    if [int(x) for x in answer] == sizes:
        return True, f"gamma={gamma}: {np.mean(sizes):.1f} viewpoints per room against {np.mean(now):.1f} at 0.95"
    return False, "not the band sizes at gamma 0.8, world by world"


@exercise("03.3", "the two positions (p, q) farthest apart in the first room",
          "np.unravel_index(graph.distances.argmax(), graph.distances.shape)")
def _03_3(answer, world):
    d = nav_graph(world.room).distances
    p, q = (int(x) for x in answer)
    if d[p, q] == d.max():
        return True, f"positions {p} and {q} are {int(d.max())} moves apart, the room's largest distance"
    return False, f"positions {p} and {q} are {int(d[p, q])} moves apart; the largest distance is {int(d.max())}"


@exercise("03.4", "the demonstration draw written out: draw(world, config) -> [(target, views, actions), ...]",
          "rng = np.random.default_rng([config.seed, zlib.crc32(room_id.encode())]); starts = start_viewpoints(room, "
          "'train'); then per demonstration the nearest or the paper's draw (see notebook 03)")
def _03_4(answer, world, demos):
    for target in ("nearest", "random"):
        cfg = dataclasses.replace(demos, target=target)
        kit = room_demonstrations(world, cfg)
        mine = [(int(t), [int(x) for x in v], [int(x) for x in a]) for t, v, a in answer(world, cfg)]
        if mine != [(t, list(v), list(a)) for t, v, a in kit]:
            first = next((i for i, (m, k) in enumerate(zip(mine, kit)) if m[0] != k[0] or m[1] != list(k[1])), None)
            return False, f"demos.target={target}: differs from room_demonstrations (first at demonstration {first})"
    return True, f"both draws equal room_demonstrations on {world.room_id} ({demos.per_room} demonstrations each)"


def room_rng(seed: int, room_id: str) -> np.random.Generator:
    """The generator a room's demonstrations are drawn with (seeded by (seed, room id))."""
    return np.random.default_rng([seed, zlib.crc32(room_id.encode())])


# --------------------------------------------------------------------------- 04 imitation learning


def expert_turn_share(demos) -> float:
    """Share of the demonstrations' steps (STOP excluded) at which the expert turns."""
    acts = demos.actions[demos.actions != 0]
    return float(np.mean(acts % 8 != 0))


@exercise("04.1", "for each expert, the share of demonstration steps (STOP excluded) at which it turns",
          "{expert: mean(a % 8 != 0 over the actions a != STOP)} of make_demonstrations(worlds, replace(config.demos, "
          "expert=expert))")
def _04_1(answer, worlds, demos):
    kit = {e: expert_turn_share(make_demonstrations(worlds, dataclasses.replace(demos, expert=e)))
           for e in ("face-motion", "keep-heading")}
    mine = {str(k): _num(v) for k, v in dict(answer).items()}
    if set(mine) == set(kit) and all(abs(mine[e] - kit[e]) < 1e-6 for e in kit):
        return True, ("the expert turns at " + ", ".join(f"{v:.0%} of {e}'s steps" for e, v in kit.items())
                      + ": what the policy must learn to imitate")
    return False, "not the two experts' turning shares (keys 'face-motion' and 'keep-heading')"


@exercise("04.2", "the IL loss with a STOP weight: loss(logits, targets, stop_weight), as batch_loss",
          "nll = -log_softmax(logits)[target] on the real steps (targets != IGNORE); weight STOP (action 0) steps "
          "by stop_weight; sum(w nll) / sum(w)")
def _04_2(answer, net, bank, batch):
    with torch.no_grad():
        logits = batch_logits(net, bank, batch)
        targets = torch.as_tensor(batch["targets"])
        for w in (1.0, 3.0):
            mine, kit = float(answer(logits, targets, w)), float(batch_loss(net, bank, batch, stop_weight=w))
            if abs(mine - kit) > 1e-5:
                return False, f"stop_weight={w:g}: yours {mine:.5f}, batch_loss {kit:.5f}"
    return True, "equal to esd_lib.train.il.batch_loss with stop_weight 1 and 3"


@exercise("04.3", "the spatial size of the ResNet's last feature map at 64 px input (with policy.image_size=64)",
          "net.cnn.stages(net.cnn.stem(torch.zeros(1, C, 64, 64))).shape[-1]; compare with 32 px")
def _04_3(answer, net):
    c = net.config.in_channels
    with torch.no_grad():
        side = {s: int(net.cnn.stages(net.cnn.stem(torch.zeros(1, c, s, s))).shape[-1]) for s in (32, 64)}
    if int(answer) == side[64]:
        return True, (f"{side[64]} x {side[64]} at 64 px against {side[32]} x {side[32]} at 32 px: four times the "
                      "pixels (and about four times the CNN time) buy a final map with some layout left")
    return False, f"{answer} is not the side of the final map at 64 px"


# --------------------------------------------------------------------------- 05 REINFORCE


def hand_episode(scores, steps: int):
    """An :class:`~esd_lib.agent.episodes.Episodes` of one episode with the given visited scores
    (s_0 .. s_steps; the STOP step repeats the last), for :func:`esd_lib.train.rl.episode_returns`."""
    s = np.full((1, T + 1), np.nan, dtype=np.float32)
    s[0, :len(scores)] = scores
    mask = np.zeros((1, T), dtype=bool)
    mask[0, :steps] = True
    zeros = torch.zeros(1, T)
    one = np.zeros(1, dtype=np.int64)
    return Episodes(world_index=one, start=one, viewpoints=np.full((1, T + 1), -1), actions=np.full((1, T), -1),
                    step_mask=mask, scores=s, nos=one + steps - 1, stopped=np.ones(1, bool),
                    sol=s[0, steps:steps + 1], s_max=np.ones(1, np.float32), log_probs=zeros, entropies=zeros)


@exercise("05.1", "the update at which the paper recipe's selection score peaks in the budget study",
          "budget['recipes']['IL+RL, paper recipe (SGD 1e-3)']: its val_update at the max of val_SoL/s_max")
def _05_1(answer, budget, updates):
    row = budget["recipes"]["IL+RL, paper recipe (SGD 1e-3)"]
    best = int(row["val_update"][int(np.argmax(row["val_SoL/s_max"]))])
    if int(answer) == best:
        return True, (f"update {best} (this run: rl.updates={updates}); the curve moves at most "
                      f"{max(row['val_SoL/s_max']) - min(row['val_SoL/s_max']):.3f} over {row['updates']} updates")
    return False, f"update {answer} is not where the paper recipe's selection curve peaks"


@exercise("05.2", "the returns G_t of the hand episode (scores 0.5, 0.7, 0.9, STOP) with rho = 0.05",
          "returns_of([0.5, 0.7, 0.9, 0.9], 0.05, beta) from the notebook's first code cell")
def _05_2(answer, beta, rho=0.05):
    _, g = episode_returns(hand_episode([0.5, 0.7, 0.9, 0.9], 3), rho, beta)
    kit = g[0, :3].numpy()
    if _close(answer, kit, 1e-5):
        return True, (f"G = {np.round(kit, 4).tolist()}: each step now costs {rho}, so a move is worth taking only "
                      f"for a score gain above {rho} (fewer steps, lower NoS)")
    return False, f"not the library's returns {np.round(kit, 4).tolist()}"


@exercise("05.3", "a 5-step episode of your own: (scores s_0..s_5 with STOP last, its undiscounted return)",
          "the return telescopes: s_5 - s_0 - 5 rho; the STOP step repeats the last score")
def _05_3(answer, rho):
    scores, total = answer
    scores = [float(x) for x in scores]
    if len(scores) != 6:
        return False, f"a 5-step episode visits 6 viewpoints' scores (s_0..s_5), not {len(scores)}"
    r, _ = episode_returns(hand_episode(scores, 5), rho, 1.0)
    kit = float(r[0, :5].sum())
    if abs(_num(total) - kit) < 1e-5 and abs(kit - (scores[-1] - scores[0] - 5 * rho)) < 1e-5:
        return True, (f"sum of rewards {kit:.4f} = s_5 - s_0 - 5 rho = {scores[-1]:.2f} - {scores[0]:.2f} "
                      f"- {5 * rho:.2f}")
    return False, f"the library's rewards sum to {kit:.4f}, you said {_num(total):.4f}"


def library_rl_update(init, worlds, starts, config):
    """(history, state_dict) after one REINFORCE update by :func:`esd_lib.train.rl.train_rl` from
    checkpoint ``init`` (no validation), in a temporary run folder."""
    cfg = dataclasses.replace(config, updates=1, progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        net, history = train_rl(worlds, starts, [], [], cfg, run_dir=Path(tmp) / "rl", init=init)
    return history, copy.deepcopy(net.state_dict())


def replay_rl_update(init, worlds, starts, config, update_fn):
    """One REINFORCE update from ``init`` replayed outside the library: the episodes train_rl draws at
    update 0, then ``update_fn(ep, returns, baseline, config) -> (loss, new baseline)``, SGD/Adam step.
    Returns (loss, new baseline, state_dict)."""
    with torch_threads(config.threads):
        seed_everything(config.seed)
        net = load_policy(init, device="cpu").train()
        opt = (torch.optim.SGD(net.parameters(), lr=config.lr) if config.optimizer == "sgd"
               else torch.optim.Adam(net.parameters(), lr=config.lr))
        bank = ObservationBank(worlds, net.config.variant, net.config.image_size, net.device)
        rng = np.random.default_rng([config.seed, 0])
        starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
        picked = starts[rng.integers(len(starts), size=config.episodes_per_update)]
        ep = run_episodes(net, worlds, picked, greedy=False, seed=int(rng.integers(2**31)), device=net.device,
                          batch=len(picked), train=True, observations=bank)
        _, returns = episode_returns(ep, config.rho, config.beta)
        loss, baseline = update_fn(ep, returns, torch.zeros(T), config)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if config.grad_clip:
            torch.nn.utils.clip_grad_norm_(net.parameters(), config.grad_clip)
        opt.step()
    return float(loss.detach()), baseline, net.state_dict()


@exercise("05.4", "one REINFORCE update written out: update(ep, returns, baseline, config) -> (loss, new baseline)",
          "loss = -(1/N) sum (G_t - b_t) log pi(a_t) over the steps taken (minus entropy_coef * mean entropy); "
          "b_t <- d b_t + (1 - d) mean of G_t over the episodes alive at t (d = config.baseline_decay)")
def _05_4(answer, init, worlds, starts, config):
    history, kit_state = library_rl_update(init, worlds, starts, config)
    _, baseline, state = replay_rl_update(init, worlds, starts, config, answer)
    if abs(float(baseline[0]) - history["baseline"][0]) > 1e-5:
        return False, (f"baseline b_0 after the update: yours {float(baseline[0]):.5f}, "
                       f"train_rl's {history['baseline'][0]:.5f}")
    off = max(float((state[k].float() - kit_state[k].float()).abs().max()) for k in kit_state)
    if off > 1e-5:
        return False, f"the weights after your update differ from train_rl's by up to {off:.2e}"
    return True, (f"the same weights as train_rl after one update (max difference {off:.1e}) and the same "
                  f"baseline b_0 = {history['baseline'][0]:.4f}")


# --------------------------------------------------------------------------- 06 the table


@exercise("06.1", "the set of table columns that meteor=false leaves out",
          "esd_lib.evaluation.caption_metrics.ALL_METRICS against the metrics the notebook keeps with meteor=false")
def _06_1(answer):
    if load_config("quick", ["meteor=false"]).meteor:
        raise RuntimeError("meteor=false leaves METEOR in the table: the check and the setting disagree")
    kept = tuple(m for m in ALL_METRICS if m != "METEOR")  # as notebooks 06 and 08 choose them
    lost = set(ALL_METRICS) - set(kept)
    if set(answer) == lost:
        return True, f"only {', '.join(sorted(lost))} goes; SoL, NoS and the other caption metrics do not change"
    return False, f"{sorted(set(answer))} is not what meteor=false leaves out"


@exercise("06.2", "the index i (in ep) of the best learned row's test episode that ends lowest relative to s_max",
          "np.argmin(ep.sol / ep.s_max); then read its instructions and its first and last captions")
def _06_2(answer, ep, worlds):
    rel = ep.sol / ep.s_max
    i = int(np.argmin(rel))
    if int(answer) != i and rel[int(answer)] > rel[i] + 1e-9:
        return False, f"episode {answer} ends at {rel[int(answer)]:.2f} s_max; one ends lower"
    w = worlds[int(ep.world_index[i])]
    last = ep.trajectory(i)[-1]
    return True, (f"episode {i} in {w.room_id} ends at {rel[i]:.2f} s_max after {ep.nos[i]} steps, at "
                  f"{str(w.scores.captions[last])!r}; the room's best reads {str(w.scores.captions[w.best])!r}")


@exercise("06.3", "SoL/s_max of IL (RGB+oracle Segm.) minus that of IL (RGB+Segm.)",
          "results['IL (RGB+oracle Segm.)']['SoL/s_max'] - results['IL (RGB+Segm.)']['SoL/s_max']")
def _06_3(answer, results):
    gap = results["IL (RGB+oracle Segm.)"]["SoL/s_max"] - results["IL (RGB+Segm.)"]["SoL/s_max"]
    if abs(_num(answer) - gap) < 1e-6:
        return True, (f"{gap:+.3f}: the exact segmentation " + ("helps" if gap > 0 else "does not help")
                      + " on this run (see the paired interval above before reading much into it)")
    return False, f"{_num(answer):+.4f} is not the difference of the two rows"


@exercise("06.4", "Look around written out: look_around(world, start) -> its actions (7 turns, a turn back, STOP)",
          "turn right (action_index(Move.NONE, 1)) 7 times via w.transitions, note w.score of each view, turn to the "
          "best one seen (first on ties) by the fewest turns, STOP")
def _06_4(answer, worlds, starts, results=None):
    starts = np.asarray(starts).reshape(-1, 2)
    if not len(starts):
        return False, "no starts to compare on: pass the notebook's starts"
    ends = []
    for wi, v in starts:
        w = worlds[int(wi)]
        mine, kit = [int(a) for a in answer(w, int(v))], look_around(w, int(v))
        if mine != kit:
            return False, f"from v{v} in {w.room_id}: yours {mine}, the library's {kit}"
        end = int(v)
        for a in kit[:-1]:
            end = int(w.transitions[end, a])
        ends.append(w.score[end] / w.s_max)
    msg = f"the library's actions from all {len(ends)} starts; mean SoL/s_max {np.mean(ends):.4f}"
    if results is not None and "Look around" in results:
        msg += f" (the table's row: {results['Look around']['SoL/s_max']:.4f})"
    return True, msg


# --------------------------------------------------------------------------- 07 the manual agent


@exercise("07.1", "after you pressed Stop: your share of s_max where you stopped",
          "model.world.score[model.viewpoint] / model.world.s_max once the episode is done")
def _07_1(answer, model):
    if not model.done:
        return False, "the episode is still running: press Stop (or model.stop()) first"
    share = float(model.world.score[model.viewpoint] / model.world.s_max)
    if abs(_num(answer) - share) < 1e-3:
        s = model.summary() or {}
        pol = (s.get("policy") or {}).get("percent")
        return True, f"you stopped at {share:.0%} of s_max" + (f"; the policy reaches {pol:.0f}% from your start"
                                                              if pol is not None else "")
    return False, f"{_num(answer):.3f} is not the score where you stopped over s_max"


@exercise("07.2", "does the policy stop on its own within max_steps = 10 from the start (True/False)",
          "run_episodes(policy, worlds, [[world_index, start]], T=10).stopped[0]")
def _07_2(answer, policy, worlds, start, max_steps=10):
    ep = run_episodes(policy, worlds, np.asarray([start]), T=max_steps)
    if bool(answer) == bool(ep.stopped[0]):
        return True, (f"it {'stops' if ep.stopped[0] else 'is cut off'} after {ep.nos[0]} steps, at "
                      f"{ep.sol[0] / ep.s_max[0]:.2f} s_max")
    return False, "look again: run it from that start with max_steps = 10"


@exercise("07.3", "the position whose headings differ most (best minus worst score over its 8 headings)",
          "np.ptp(world.score.reshape(-1, 8), axis=1).argmax()")
def _07_3(answer, world):
    spread = np.ptp(np.asarray(world.score).reshape(-1, 8), axis=1)
    p = int(answer)
    if abs(spread[p] - spread.max()) < 1e-9:
        h = np.asarray(world.score).reshape(-1, 8)[p]
        return True, (f"position {p}: heading {int(h.argmax()) * 45}° scores {h.max() / world.s_max:.2f} s_max, "
                      f"{int(h.argmin()) * 45}° {h.min() / world.s_max:.2f}")
    return False, f"position {p}'s headings differ by {spread[p]:.3f}; the largest spread is {spread.max():.3f}"


@exercise("07.4", "the map's colours written out: colours(world) -> (P,) best heading's score / s_max per position",
          "reshape the (V,) scores to (P, 8) (v = p * 8 + h), take the max over headings, divide by s_max")
def _07_4(answer, world):
    kit = best_per_position(world.score) / world.s_max
    if _close(answer(world), kit, 1e-6):
        return True, f"equal to esd_lib.app.plots.best_per_position / s_max on {len(kit)} positions of {world.room_id}"
    return False, "differs from best_per_position(world.score) / world.s_max"


# --------------------------------------------------------------------------- 08 other description tasks


@exercise("08.1", "the number of regions DenseDescriber(min_confidence=0.6) keeps for each of the given views",
          "DenseDescriber(min_confidence=0.6).describe(images): len(d.regions) per view")
def _08_1(answer, images, min_confidence=0.6):
    strict = [len(d.regions) for d in DenseDescriber(min_confidence=min_confidence).describe(images)]
    loose = [len(d.regions) for d in DenseDescriber().describe(images)]
    if [int(x) for x in answer] == strict:
        return True, (f"{sum(strict)} regions at {min_confidence} against {sum(loose)} at the default "
                      f"{DenseDescriber().min_confidence}: fewer phrases, each weighted by its C(w)")
    return False, "not the region counts at min_confidence=0.6"


@exercise("08.2", "sim with k = 1 (boxes dropped) for the given detections and dense descriptions",
          "score_description(dets, Description(d.caption), config.score, V)[0].sim per view")
def _08_2(answer, detections, descriptions, score, vectors):
    plain = [score_description(list(de), Description(d.caption), score, vectors)[0].sim
             for de, d in zip(detections, descriptions)]
    dense = [score_description(list(de), d, score, vectors)[0].sim for de, d in zip(detections, descriptions)]
    if _close(answer, plain, 1e-5):
        return True, f"mean sim {np.mean(plain):.3f} with k = 1 against {np.mean(dense):.3f} with k = IoU * C"
    return False, "not the k = 1 similarities"


@exercise("08.3", "the index of a view whose paragraph names an object no true region names (a hallucination)",
          "set(caption_nouns(paragraph)) - nouns of corpus.regions[i]'s phrases; keep object nouns (noun_terms)")
def _08_3(answer, paragraphs, regions, score):

    def invented(i):
        there = {n for t in regions[i] for p in t.phrases for n in caption_nouns(p)}
        return sorted(set(noun_terms(paragraphs[i], score)) - there)

    i = int(answer)
    extra = invented(i)
    if extra:
        n = sum(bool(invented(j)) for j in range(len(paragraphs)))
        return True, (f"view {i}'s paragraph names {extra}, which no true region names "
                      f"({n} of {len(paragraphs)} views do)")
    return False, f"every object noun of view {i}'s paragraph names a true region"


@exercise("08.4", "k(o, w) = IoU(BB(o), BB(w)) * C(w) written out: k(object_boxes, region_boxes, confidences)",
          "boxes are (x0, y0, x1, y1); intersection = max(0, min(x1) - max(x0)) * max(0, min(y1) - max(y0))")
def _08_4(answer):
    rng = np.random.default_rng(0)

    def boxes(n):
        a = rng.uniform(0, 48, (n, 2))
        return np.concatenate([a, a + rng.uniform(1, 16, (n, 2))], 1)

    obj, reg, conf = boxes(5), boxes(4), rng.uniform(0.3, 1, 4)
    kit = dense_weights(obj, reg, conf)
    if _close(answer(obj, reg, conf), kit, 1e-6):
        return True, "equal to esd_lib.scoring.matching.dense_weights on 5 objects x 4 regions"
    return False, "differs from dense_weights on random boxes"
