"""Every notebook exercise has a hint, a check, and a worked solution the check calls right.

The solutions are ``notebooks/solutions/NN_name.py`` (``ex_NN_k(**context)`` returns the answer of
exercise "NN.k"). Contexts are small: the stand-in worlds of tests/worlds.py where the score does
not matter, and the quick preset's cached worlds (``make reproduce`` builds them before the tests)
where it does. A placeholder answer (None) must print "not yet" and raise nothing.
"""
import dataclasses
import importlib.util
import json
import re
import zlib

import numpy as np
import pytest
import torch

from esd_lib.agent.episodes import RandomPolicy, StayPolicy, all_starts, run_episodes
from esd_lib.agent.navigation import nav_graph, start_viewpoints
from esd_lib.agent.policy import NavPolicy, ObservationBank
from esd_lib.annotations.regions import target_corpus
from esd_lib.app.exercises import EXERCISES, check, hint, judge
from esd_lib.app.exercises.ex05 import library_rl_update, replay_rl_update
from esd_lib.app.stepper import StepperModel
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.core.checkpoints import save_training
from esd_lib.core.runtime import seed_everything
from esd_lib.describers.dense import DenseDescriber
from esd_lib.describers.registry import describer_by_name
from esd_lib.describers.show_and_tell import DEFAULT_CAPTIONER, load_captioner
from esd_lib.paper import T as HORIZON
from esd_lib.perception.segmentation import load_predicted_classes
from esd_lib.pipeline import load_worlds
from esd_lib.renders.views import load_views, views_file
from esd_lib.scoring import vectors
from esd_lib.sim import load_room
from esd_lib.train.il import make_batch

from worlds import stand_in_world

NOTEBOOKS = REPO / "notebooks"
SOLUTIONS = NOTEBOOKS / "solutions"


def solutions(stem: str):
    spec = importlib.util.spec_from_file_location(f"solutions_{stem}", SOLUTIONS / f"{stem}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def assert_right(capsys, eid: str, context: dict, stem: str):
    answer = getattr(solutions(stem), "ex_" + eid.replace(".", "_"))(**context)
    check(eid, answer, **context)
    out = capsys.readouterr().out
    assert out.startswith(f"{eid} right:"), out


def notebook_exercises(stem: str) -> list[str]:
    """The ids checked in a notebook's code cells."""
    return sorted(set(re.findall(r'check\("(\d\d\.\d+)"', (NOTEBOOKS / f"{stem}.py").read_text())))


STEMS = sorted(p.stem for p in NOTEBOOKS.glob("[0-9][0-9]_*.py"))


@pytest.mark.parametrize("stem", STEMS)
def test_every_exercise_is_checked_in_its_notebook_and_solved(stem):
    nn = stem[:2]
    registered = sorted(e for e in EXERCISES if e.startswith(nn + "."))
    assert registered, f"{stem}: no exercises registered in esd_lib.app.exercises"
    assert notebook_exercises(stem) == registered, f"{stem}: the notebook checks {notebook_exercises(stem)}"
    module = solutions(stem)
    for eid in registered:
        assert hasattr(module, "ex_" + eid.replace(".", "_")), f"no solution for {eid} in solutions/{stem}.py"
        assert EXERCISES[eid].hints and all(EXERCISES[eid].hints), eid


def test_a_placeholder_or_failing_answer_is_not_yet_and_raises_nothing(capsys):
    for eid in EXERCISES:
        ok, why = judge(eid, None)
        assert not ok and "replace None" in why
    check("06.4", lambda w, v: 1 / 0, worlds=[stand_in_world("FloorPlan420", size=16)], starts=[[0, 0]])
    assert "not yet" in capsys.readouterr().out
    check("03.3", (0, 0), world=stand_in_world("FloorPlan420", size=16))
    out = capsys.readouterr().out
    assert out.startswith("03.3 not yet:") and "hint" in out and EXERCISES["03.3"].hints[0] in out


#: The exercises whose one hint used to be the answer itself: now a nudge first, the recipe last.
TIERED = ("02.1", "02.2", "03.3", "03.4", "05.2", "05.4", "06.2", "06.3", "07.2", "07.3")


@pytest.mark.parametrize("eid", TIERED)
def test_hints_go_from_a_nudge_to_the_answer(eid):
    hints = EXERCISES[eid].hints
    assert len(hints) >= 2, f"{eid} has one hint: {hints}"
    recipe = re.findall(r"[A-Za-z_.]+\(", hints[-1])  # the calls the last hint spells out
    assert not [c for c in recipe if c in hints[0]], f"{eid}'s first hint already names {recipe}"


def test_hint_prints_the_next_tier_each_call_and_returns_nothing(capsys, monkeypatch):
    from esd_lib.app import exercises_registry

    monkeypatch.setattr(exercises_registry, "_hints_shown", {})
    hints = EXERCISES["02.1"].hints
    printed = []
    for _ in range(len(hints) + 1):  # one call past the last tier repeats it
        assert hint("02.1") is None
        printed.append(capsys.readouterr().out)
    assert [h in out for h, out in zip(hints, printed)] == [True] * len(hints)
    assert printed[0].startswith(f"02.1 hint 1 of {len(hints)}") and hints[-1] not in printed[0]
    assert hints[-1] in printed[-1] and hints[-1] in printed[-2]
    hint("02.1", level=1)
    assert hints[0] in capsys.readouterr().out
    hint("02.1")  # counting goes on from the tier asked for
    assert hints[1] in capsys.readouterr().out
    hint("02.1", level=len(hints) + 1)
    assert capsys.readouterr().out.strip() == f"02.1 has hints 1 to {len(hints)}, not {len(hints) + 1}"
    hint("99.9")
    assert capsys.readouterr().out.startswith("there is no exercise '99.9'")


def test_check_shows_only_the_first_hint(capsys):
    check("07.3", 0, world=stand_in_world("FloorPlan420", size=16))
    out = capsys.readouterr().out
    hints = EXERCISES["07.3"].hints
    assert out.startswith("07.3 not yet:") and hints[0] in out and hints[-1] not in out, out


def test_a_lone_string_for_a_set_of_names_gets_one_clear_line(quick):
    room = load_room("FloorPlan401")
    contexts = {"06.1": {}, "02.2": {"score": quick.score},
                "00.2": {"room": room, "viewpoints": room.all_viewpoints()[:2], "size": 16}}
    for eid, context in contexts.items():
        ok, why = judge(eid, "METEOR", **context)  # a string, not {"METEOR"}: once split into its letters
        assert not ok and why.startswith("expected a set of names") and "\n" not in why, (eid, why)


@pytest.fixture(scope="module")
def quick():
    return load_config("quick")


@pytest.fixture(scope="module")
def stand_ins():
    return [stand_in_world("FloorPlan420", size=16), stand_in_world("FloorPlan407", size=16)]


@pytest.fixture(scope="module")
def valtest(quick):
    return load_worlds(quick, "valtest")[:1]


def test_00(capsys, quick):
    stem = "00_environment"
    assert_right(capsys, "00.1", {"room_id": "FloorPlan401"}, stem)
    room = load_room("FloorPlan401")
    assert_right(capsys, "00.2", {"room": room, "viewpoints": room.all_viewpoints()[:8], "size": 32}, stem)
    rid = quick.rooms("valtest")[0]
    exact = load_views(rid, quick.render).class_ids[:16]
    predicted = load_predicted_classes(views_file(rid, quick.render))[:16]
    assert_right(capsys, "00.3", {"predicted": predicted, "exact": exact}, stem)


def test_01(capsys, quick):
    stem = "01_captioner"
    model, _ = load_captioner(DEFAULT_CAPTIONER)
    images = load_views(quick.rooms("valtest")[0], quick.render).rgb[:4]
    table = {"small run (this notebook)": {"CIDEr": 0.31}, "shipped weights": {"CIDEr": 0.62}}
    assert_right(capsys, "01.1", {"table": table}, stem)
    assert_right(capsys, "01.2", {"model": model, "images": images}, stem)
    assert_right(capsys, "01.3", {"model": model.eval(), "images": images[:2]}, stem)


def test_02(capsys, quick, valtest):
    stem = "02_viewpoint_scoring"
    w = valtest[0]
    assert_right(capsys, "02.1", {"worlds": valtest, "score": quick.score}, stem)
    assert_right(capsys, "02.2", {"score": quick.score}, stem)
    class_ids = load_views(w.room_id, quick.render).class_ids
    assert_right(capsys, "02.3", {"world": w, "class_ids": class_ids, "score": quick.score}, stem)
    assert_right(capsys, "02.4", {"world": w, "score": quick.score}, stem)


def test_03(capsys, quick, stand_ins):
    stem = "03_demonstrations"
    demos = dataclasses.replace(quick.demos, per_room=6)
    assert_right(capsys, "03.1", {"worlds": stand_ins, "demos": demos}, stem)
    assert_right(capsys, "03.2", {"worlds": stand_ins}, stem)
    assert_right(capsys, "03.3", {"world": stand_ins[0]}, stem)
    assert_right(capsys, "03.4", {"world": stand_ins[0], "demos": demos}, stem)


def written_out_draw(world, config):
    """Notebook 03's written-out draw (both demos.target rules), the copy 03.4 once took."""
    rng = np.random.default_rng([config.seed, zlib.crc32(world.room_id.encode())])
    graph = nav_graph(world.room)
    band = world.targets(config.gamma)
    starts = start_viewpoints(world.room, "train")
    out = []
    for _ in range(config.per_room):
        if config.target == "nearest":
            start = int(rng.choice(starts))
            d = graph.viewpoint_distance(np.full(len(band), start), band)
            target = int(rng.choice(band[d == d.min()]))
        else:
            target = int(rng.choice(band))
            start = int(rng.choice(starts[graph.viewpoint_distance(starts, target) + 1 <= config.max_len]))
        actions = graph.shortest_actions(start, target, config.expert)
        views = [start]
        for a in actions[:-1]:
            views.append(int(world.transitions[views[-1], a]))
        out.append((target, views, actions))
    return out


def test_03_4_a_copy_of_the_written_out_draw_is_not_yet(quick, stand_ins):
    demos = dataclasses.replace(quick.demos, per_room=6)
    for target in ("nearest", "random"):
        ok, why = judge("03.4", written_out_draw, world=stand_ins[0], demos=dataclasses.replace(demos, target=target))
        assert not ok and why.startswith("not the farthest draw on FloorPlan420: demonstration "), why
    ok, why = judge("03.4", written_out_draw, world=stand_ins[0], demos=demos)
    assert "steps from the start" in why and "the farthest band viewpoints are" in why, why  # a nearer target
    draw = solutions("03_demonstrations").draw
    ok, why = judge("03.4", lambda w, c: draw(w, dataclasses.replace(c, expert="keep-heading")), world=stand_ins[0],
                    demos=demos)
    assert not ok and "actions differ at step" in why and "expert='face-motion'" in why, why
    ok, why = judge("03.4", lambda w, c: draw(w, c)[:-1], world=stand_ins[0], demos=demos)
    assert not ok and why.endswith("your draw gave 5 demonstrations, config.per_room is 6"), why


def test_04(capsys, quick, stand_ins):
    from esd_lib.agent.demonstrations import make_demonstrations
    stem = "04_imitation_learning"
    demos = dataclasses.replace(quick.demos, per_room=4)
    assert_right(capsys, "04.1", {"worlds": stand_ins, "demos": demos}, stem)
    seed_everything(0)
    net = NavPolicy(quick.policy)
    bank = ObservationBank(stand_ins[:1], quick.policy.variant, quick.policy.image_size)
    d = make_demonstrations(stand_ins[:1], demos)
    batch = make_batch(d, np.arange(len(d)), bank, bank.transitions)
    assert_right(capsys, "04.2", {"net": net, "bank": bank, "batch": batch}, stem)
    assert_right(capsys, "04.3", {"net": net}, stem)


def test_05(capsys, quick, stand_ins, tmp_path):
    stem = "05_rl_finetuning"
    budget = json.loads((REPO / "benchmarks" / "results" / "rl_budget.json").read_text())
    assert_right(capsys, "05.1", {"budget": budget, "updates": quick.rl.updates}, stem)
    assert_right(capsys, "05.2", {"beta": quick.rl.beta}, stem)
    assert_right(capsys, "05.3", {"rho": quick.rl.rho}, stem)
    seed_everything(0)
    net = NavPolicy(quick.policy)
    init = save_training(tmp_path / "init.pt", net, {"policy_config": net.config.to_dict()})
    config = dataclasses.replace(quick.rl, episodes_per_update=4)
    starts = all_starts(stand_ins[:1], "train")[:40]
    assert_right(capsys, "05.4", {"init": init, "worlds": stand_ins[:1], "starts": starts, "config": config}, stem)


def kit_baseline_update(ep, returns, baseline, config):
    """Notebook 05's written-out update (one b_t per step), the copy 05.4 once took."""
    mask = torch.as_tensor(ep.step_mask, dtype=torch.float32)
    adv = ((returns - baseline[None, :]) * mask).detach()
    loss = -(adv * ep.log_probs * mask).sum() / len(ep)
    alive = mask.sum(0)
    mean_g = torch.where(alive > 0, (returns * mask).sum(0) / alive.clamp(min=1), baseline)
    return loss, config.baseline_decay * baseline + (1 - config.baseline_decay) * mean_g


def test_05_4_the_kit_baseline_or_a_baseline_left_out_of_the_loss_is_not_yet(quick, stand_ins, tmp_path):
    seed_everything(0)
    net = NavPolicy(quick.policy)
    init = save_training(tmp_path / "init.pt", net, {"policy_config": net.config.to_dict()})
    context = {"init": init, "worlds": stand_ins[:1], "starts": all_starts(stand_ins[:1], "train")[:40],
               "config": dataclasses.replace(quick.rl, episodes_per_update=4)}
    # the replay draws train_rl's episodes: the kit's own update from b_t = 0 gives train_rl's weights
    history, kit_state = library_rl_update(**context)
    _, b, state = replay_rl_update(**context, update_fn=kit_baseline_update)
    assert abs(float(b[0]) - history["baseline"][0]) < 1e-6
    assert max(float((state[k] - kit_state[k]).abs().max()) for k in kit_state) < 1e-6
    ok, why = judge("05.4", kit_baseline_update, **context)  # indexes the 0-d b as a (T,) b_t
    assert not ok and why.startswith("your update raised IndexError") and "not a b_t per step" in why, why
    reinforce_update = solutions("05_rl_finetuning").reinforce_update

    def per_step_mean(ep, returns, baseline, config):  # the scalar b in the loss, but b_t means
        loss = reinforce_update(ep, returns, baseline, config)[0]
        mask = torch.as_tensor(ep.step_mask, dtype=torch.float32)
        return loss, 0.9 * baseline + 0.1 * (returns * mask).sum(0) / mask.sum(0).clamp(min=1)

    ok, why = judge("05.4", per_step_mean, **context)
    assert not ok and why.startswith(f"your new baseline holds {HORIZON} numbers, a b_t per step"), why

    def no_baseline_in_loss(ep, returns, baseline, config):
        loss, _ = reinforce_update(ep, returns, torch.tensor(0.0), config)
        return loss, reinforce_update(ep, returns, baseline, config)[1]

    ok, why = judge("05.4", no_baseline_in_loss, **context)
    assert not ok and why.startswith("the new baseline is right, but the weights") and "every G_t" in why, why

    def decay_backwards(ep, returns, baseline, config):  # b <- (1 - d) b + d mean G
        loss, new = reinforce_update(ep, returns, baseline, config)
        mean_g = (new - config.baseline_decay * baseline) / (1 - config.baseline_decay)
        return loss, (1 - config.baseline_decay) * baseline + config.baseline_decay * mean_g

    ok, why = judge("05.4", decay_backwards, **context)
    assert not ok and why.startswith("new baseline: yours"), why


def test_06(capsys, stand_ins):
    stem = "06_results_table"
    assert_right(capsys, "06.1", {}, stem)
    starts = all_starts(stand_ins, "train")[::37][:24]
    ep = run_episodes(RandomPolicy(), stand_ins, starts, greedy=False, seed=0)
    assert_right(capsys, "06.2", {"ep": ep, "worlds": stand_ins}, stem)
    results = {"IL (RGB+oracle Segm.)": {"SoL/s_max": 0.81}, "IL (RGB+Segm.)": {"SoL/s_max": 0.79}}
    assert_right(capsys, "06.3", {"results": results}, stem)
    assert_right(capsys, "06.4", {"worlds": stand_ins, "starts": starts}, stem)
    assert_right(capsys, "06.5", {"episodes": ep, "worlds": stand_ins, "starts": starts}, stem)


def test_07(capsys, stand_ins):
    stem = "07_manual_agent"
    model = StepperModel(stand_ins, seed=0)
    assert_right(capsys, "07.1", {"model": model}, stem)
    seed_everything(0)
    start = all_starts(stand_ins, "train")[5]
    assert_right(capsys, "07.2", {"policy": StayPolicy(), "worlds": stand_ins, "start": start}, stem)
    assert_right(capsys, "07.3", {"world": stand_ins[0]}, stem)
    assert_right(capsys, "07.4", {"world": stand_ins[0]}, stem)


def test_08(capsys, quick, valtest):
    stem = "08_other_description_tasks"
    w = valtest[0]
    views = load_views(w.room_id, quick.render)
    pick = np.linspace(0, w.num_viewpoints - 1, 4).astype(int)
    images = views.rgb[pick]
    assert_right(capsys, "08.1", {"images": images}, stem)
    dense = DenseDescriber().describe(images)
    context = {"detections": [w.scores.detections[v] for v in pick], "descriptions": dense, "score": quick.score,
               "vectors": vectors.load_default()}
    assert_right(capsys, "08.2", context, stem)
    corpus = target_corpus([w.room_id], quick.render, stride=max(1, w.num_viewpoints // 24))
    paragraphs = [d.caption for d in describer_by_name("paragraph").describe(corpus.images)]
    assert_right(capsys, "08.3", {"paragraphs": paragraphs, "regions": corpus.regions, "score": quick.score}, stem)
    assert_right(capsys, "08.4", {}, stem)
