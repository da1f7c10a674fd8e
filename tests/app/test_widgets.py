"""The manual-agent app, driven through Button.click() (ipywidgets fires handlers without a browser)."""
import io

import matplotlib.pyplot as plt
import numpy as np
import pytest
import torch
from PIL import Image as PILImage

from esd_lib.agent.actions import NUM_MOVES, STOP, Move, action_index
from esd_lib.agent.env import ESDEnv
from esd_lib.agent.episodes import run_episodes
from esd_lib.agent.navigation import start_viewpoints
from esd_lib.agent.policy import NavPolicy
from esd_lib.agent.yardsticks import look_around
from esd_lib.app.instructions import describe_action
from esd_lib.app.pictures import segmentation_legend_html
from esd_lib.app.stepper import StepperModel, parse_start, room_label
from esd_lib.app.widgets import AgentStepper
from esd_lib.config import PolicyConfig
from esd_lib.core.runtime import seed_everything
from esd_lib.sim import CLASS_NAMES

from worlds import stand_in_world

torch.set_num_threads(1)
ROOMS = ("FloorPlan426", "FloorPlan427")  # val/test rooms: they have val and test starts


@pytest.fixture(scope="module")
def worlds():
    return [stand_in_world(r, size=16) for r in ROOMS]


@pytest.fixture(scope="module")
def tiny_policy():
    seed_everything(0)
    return NavPolicy(PolicyConfig(image_size=16, widths=(8, 8, 8, 8), bow_embed=8, action_embed=4, hidden=16)).eval()


def app(worlds, **kw):
    kw.setdefault("show_map", False)  # the mini-map costs ~0.1 s a redraw; some tests check it
    kw.setdefault("human_px", 32)  # a small human view keeps the renders cheap; one test checks 256 px
    kw.setdefault("policy_delay", 0)  # no animation pauses in tests; one test checks the delay
    return AgentStepper(worlds, **kw)


def open_and_walled(world):
    """A viewpoint with every move available, and one where some moves are not."""
    free = world.transitions[:, ::8] >= 0  # (V, 9) move availability
    return int(np.flatnonzero(free.all(1))[0]), int(np.flatnonzero(~free.all(1))[0])


def shown(widget) -> list:
    """Every widget in the app's layout tree."""
    out = [widget]
    for child in getattr(widget, "children", ()):
        out.extend(shown(child))
    return out


def outputs_text(out) -> str:
    return "".join(o.get("text", "") for o in out.outputs)


def test_move_changes_viewpoint_image_and_step_counter(worlds):
    s = app(worlds, show_map=True)
    m = s.model
    start, _ = open_and_walled(m.world)
    m.reset(start=start)
    before_rgb, before_map = s.rgb.value, s.minimap.value
    assert s.step_label.value == "step 0"
    s.move_buttons[1].click()  # forward
    assert m.viewpoint == m.world.transitions[start, action_index(1, 0)]
    assert m.trajectory == [start, m.viewpoint] and m.steps == 1
    assert s.step_label.value == "step 1"
    assert s.rgb.value != before_rgb and s.minimap.value != before_map
    assert s.rgb.value[:8] == b"\x89PNG\r\n\x1a\n" and not s.out.outputs


def test_buttons_have_stable_descriptions_and_css_classes(worlds):
    s = app(worlds)
    for move, b in s.move_buttons.items():
        assert f"esd-move-{Move(move).label}" in b._dom_classes and "esd-move" in b._dom_classes
    assert "forward" in s.move_buttons[1].description
    for b, css in ((s.turn_left, "esd-turn-left"), (s.turn_right, "esd-turn-right"), (s.stop_button, "esd-stop"),
                   (s.reset_button, "esd-reset"), (s.rgb, "esd-rgb"), (s.step_label, "esd-step")):
        assert css in b._dom_classes


def test_unavailable_moves_are_disabled_and_not_silent(worlds):
    s = app(worlds)
    m = s.model
    _, walled = open_and_walled(m.world)
    m.reset(start=walled)
    free = m.world.transitions[walled, ::8] >= 0
    for move in range(1, NUM_MOVES):
        assert s.move_buttons[move].disabled == (not free[move]), Move(move).label
    assert not s.turn_left.disabled and not s.turn_right.disabled  # turning is always possible
    blocked = int(np.flatnonzero(~free)[0])
    s.move_buttons[blocked].click()  # a script can still click a disabled button: it must say why
    assert m.steps == 0 and m.viewpoint == walled
    assert "not available" in outputs_text(s.out) and "ValueError" in s.message.value
    with pytest.raises(ValueError, match="not available"):
        m.move(blocked)


def test_turn_buttons_and_the_no_move_button(worlds):
    s = app(worlds)
    m = s.model
    p, h = divmod(m.viewpoint, 8)
    s.turn_right.click()
    assert m.viewpoint == p * 8 + (h + 1) % 8
    s.turn_left.click()
    s.turn_left.click()
    assert m.viewpoint == p * 8 + (h - 1) % 8 and m.steps == 3
    centre = s.move_buttons[0]
    assert centre.disabled  # no move and no turn would be STOP
    s.turn.value = 4
    assert not centre.disabled
    centre.click()
    assert m.viewpoint == p * 8 + (h + 3) % 8 and m.actions[-1] == action_index(0, 4)
    with pytest.raises(ValueError, match="STOP"):
        m.move(0)


def test_a_move_with_a_turn_is_one_action(worlds):
    s = app(worlds)
    m = s.model
    start, _ = open_and_walled(m.world)
    m.reset(start=start)
    s.turn.value = 2
    s.move_buttons[3].click()  # right, then turn right 90 degrees
    assert m.actions == [action_index(3, 2)] and m.viewpoint == m.world.transitions[start, action_index(3, 2)]


def test_stop_ends_the_episode_until_reset(worlds):
    s = app(worlds, policy=None)
    m = s.model
    start = m.viewpoint
    s.stop_button.click()
    assert m.terminated and m.done and m.actions == [STOP] and m.viewpoint == start
    assert "stopped" in s.step_label.value
    assert all(b.disabled for b in s.move_buttons.values())
    assert s.turn_left.disabled and s.turn_right.disabled and s.stop_button.disabled
    assert not s.reset_button.disabled and not s.room.disabled
    with pytest.raises(RuntimeError, match="reset"):
        m.rotate(1)
    s.reset_button.click()
    assert not m.done and m.steps == 0 and s.step_label.value == "step 0"
    assert not s.stop_button.disabled and not s.turn_left.disabled


def test_reset_at_a_chosen_or_random_start(worlds):
    s = app(worlds, starts="test", seed=3)
    m = s.model
    s.turn_right.click()
    s.start.value = "12"
    s.reset_button.click()
    assert m.viewpoint == 12 and m.trajectory == [12] and m.steps == 0
    s.start.value = ""
    for _ in range(3):
        s.reset_button.click()
        assert m.viewpoint in set(start_viewpoints(m.world.room, "test").tolist())
    s.start.value = "not a number"
    s.reset_button.click()
    assert "enter a viewpoint 0.." in s.start_note.value and m.steps == 0


def test_episode_runs_out_of_steps(worlds):
    s = app(worlds, max_steps=3)
    for _ in range(3):
        s.turn_right.click()
    assert s.model.truncated and "out of steps" in s.step_label.value and s.turn_right.disabled


def test_policy_step_and_episode_set_the_instruction(worlds, tiny_policy):
    s = app(worlds, policy=tiny_policy)
    m = s.model
    assert s.policy_step_button in shown(s) and s.policy_episode_button in shown(s)
    s.policy_step_button.click()
    assert m.steps == 1 and m._state is not None
    assert s.instruction.value == "policy: " + describe_action(m.actions[-1]) and m.last_instruction
    s.policy_episode_button.click()
    assert m.done and s.policy_step_button.disabled
    assert m.steps == len(m.actions) and m.last_instruction == describe_action(m.actions[-1])
    s.reset_button.click()
    assert m._state is None and s.instruction.value == "" and not s.policy_step_button.disabled


def test_policy_episode_matches_run_episodes(worlds, tiny_policy):
    """The stepper keeps the LSTM state across steps exactly as the batched rollout does."""
    m = StepperModel(worlds, policy=tiny_policy)
    w = m.room_ids.index(m.room_id)
    start = m.viewpoint
    actions = m.policy_episode()
    ref = run_episodes(tiny_policy, worlds, [[w, start]], T=m.env.max_steps, greedy=True)
    assert actions == ref.actions[0][ref.step_mask[0]].tolist()
    assert m.trajectory == ref.trajectory(0)


def test_no_policy_means_no_policy_buttons(worlds):
    s = app(worlds)
    assert s.policy_step_button not in shown(s) and s.policy_step_button.disabled
    s.policy_step_button.click()
    assert "no policy" in outputs_text(s.out)


def test_callback_errors_show_in_the_output_widget(worlds, monkeypatch):
    s = app(worlds)

    def boom(*_):
        raise RuntimeError("boom from a callback")

    monkeypatch.setattr(s.model, "rotate", boom)
    s.turn_right.click()  # must not raise: the error is for the person looking at the widget
    text = outputs_text(s.out)
    assert "Traceback" in text and "boom from a callback" in text
    assert "boom from a callback" in s.message.value
    monkeypatch.undo()
    s.turn_right.click()
    assert s.message.value == "" and s.model.steps == 1


def test_room_picker_switches_worlds(worlds):
    s = app(worlds, show_map=True)
    m = s.model
    other = next(r for r in ROOMS if r != m.room_id)
    s.turn_right.click()
    before_rgb, before_map = s.rgb.value, s.minimap.value
    s.room.value = other
    assert m.room_id == other and m.world is worlds[ROOMS.index(other)]
    assert m.steps == 0 and m.trajectory == [m.viewpoint]
    assert s.minimap.value != before_map and s.rgb.value != before_rgb
    m.pick_room(ROOMS[0])  # from code: the dropdown follows without switching twice
    assert s.room.value == ROOMS[0] and m.room_id == ROOMS[0] and not s.out.outputs


def test_accepts_an_env(worlds):
    env = ESDEnv(list(worlds), starts="val")
    s = app(env)
    assert s.model.env is env and [value for _, value in s.room.options] == list(ROOMS)
    assert s.model.viewpoint in set(start_viewpoints(env.world.room, "val").tolist())


def test_info_panel_shows_caption_detections_and_score_terms(worlds):
    s = app(worlds)
    m = s.model
    t = m.score_terms()
    assert abs(t["sim"] + t["richness"] - t["score"]) < 1e-5
    assert m.caption() in s.info.value and f"{t['score']:.3f}" in s.info.value
    assert "detections" in s.info.value and "sim + &lambda;|O|/N" in s.info.value


# --------------------------------------------------------------------------- the start box, errors, the picker
def test_parse_start_says_what_to_type():
    assert parse_start("", 40) is None and parse_start("  ", 40) is None
    assert parse_start(" 7 ", 40) == 7 and parse_start("39", 40) == 39
    for bad in ("abc", "99999", "-1", "40", "1.5"):
        with pytest.raises(ValueError, match=r"^enter a viewpoint 0\.\.39, or leave it empty for a random start$"):
            parse_start(bad, 40)


@pytest.mark.parametrize("typed", ["abc", "99999"])
def test_start_box_rejects_with_a_message_next_to_reset_not_a_traceback(worlds, typed):
    s = app(worlds)
    m = s.model
    s.turn_right.click()
    before = (m.viewpoint, m.steps)
    s.start.value = typed
    s.reset_button.click()
    n = m.world.num_viewpoints
    assert f"enter a viewpoint 0..{n - 1}, or leave it empty for a random start" in s.start_note.value
    assert (m.viewpoint, m.steps) == before  # nothing was reset
    assert not s.out.outputs and s.message.value == ""  # no traceback for a typing slip
    s.start.value = "3"
    s.reset_button.click()
    assert s.start_note.value == "" and m.viewpoint == 3 and m.steps == 0


def test_an_error_is_cleared_by_the_next_successful_action(worlds):
    s = app(worlds)
    m = s.model
    _, walled = open_and_walled(m.world)
    m.reset(start=walled)
    blocked = int(np.flatnonzero(~m.available_moves())[0])
    s.move_buttons[blocked].click()
    assert "Traceback" in outputs_text(s.out) and "ValueError" in s.message.value
    s.turn_right.click()
    assert not s.out.outputs and s.message.value == "" and m.steps == 1


def test_rooms_in_the_picker_are_labelled_with_their_category(worlds):
    s = app(worlds)
    labels = [label for label, _ in s.room.options]
    assert labels == [room_label(w) for w in worlds]
    assert labels[0] == f"{ROOMS[0]} · {worlds[0].room.category.replace('_', ' ')}" and "bathroom" in labels[0]


def test_the_turn_menu_goes_back_to_no_turn_after_a_move(worlds):
    s = app(worlds)
    m = s.model
    start, _ = open_and_walled(m.world)
    m.reset(start=start)
    s.turn.value = 2
    s.move_buttons[1].click()
    assert m.actions == [action_index(1, 2)] and s.turn.value == 0
    assert s.move_buttons[0].disabled  # no move and no turn again: the centre button waits for a turn
    move = int(np.flatnonzero(m.available_moves()[1:])[0]) + 1
    s.move_buttons[move].click()
    assert m.actions[-1] == action_index(move, 0)  # the turn was for one move only


# --------------------------------------------------------------------------- pictures: views, legend, map
def png_size(data: bytes) -> tuple[int, int]:
    return PILImage.open(io.BytesIO(data)).size


def test_human_view_is_the_same_camera_rendered_larger_and_cached(worlds):
    m = StepperModel(worlds)
    size = m.world.rgb.shape[1]
    np.testing.assert_array_equal(m.human_view(size), m.rgb())  # same renderer and camera as the world
    big = m.human_view(128)
    assert big.shape == (128, 128, 3) and big.dtype == np.uint8
    assert m.human_view(128) is big  # cached per viewpoint: no second render
    m.rotate(1)
    assert m.human_view(128) is not big


def test_app_shows_crisp_agent_view_and_a_256_px_human_view(worlds):
    s = app(worlds, human_px=256)
    assert png_size(s.rgb.value) == (256, 256) and png_size(s.human.value) == (256, 256)
    assert png_size(s.seg.value) == (256, 256)
    for image in (s.rgb, s.human, s.seg):
        assert image.layout.width == image.layout.height == image.layout.min_width == "256px"
    assert "esd-crisp" in s.rgb._dom_classes and "image-rendering: pixelated" in s.children[0].value
    rgb = np.asarray(PILImage.open(io.BytesIO(s.rgb.value)).convert("RGB"))
    k = 256 // s.model.world.rgb.shape[1]
    np.testing.assert_array_equal(rgb[::k, ::k], s.model.rgb())  # nearest neighbour: the pixels as they are


def test_segmentation_legend_names_the_classes_in_view(worlds):
    s = app(worlds)
    m = s.model
    classes = m.classes_in_view()
    ids = np.unique(m.world.segmentation[m.viewpoint])
    assert sorted(name for name, _, _ in classes) == sorted(CLASS_NAMES[i] for i in ids)
    assert abs(sum(share for _, _, share in classes) - 1) < 1e-6
    assert [share for _, _, share in classes] == sorted((share for _, _, share in classes), reverse=True)
    name, colour, _ = classes[0]
    assert name in s.seg_legend.value and f"rgb{colour}" in s.seg_legend.value
    assert "Sofa" not in segmentation_legend_html([("Sofa", (1, 2, 3), 0.001)])  # specks are left out


def test_map_colours_the_current_heading_as_percent_of_s_max(worlds):
    s = app(worlds, show_map=True)
    m = s.model
    values = m.heading_scores()
    positions = m.world.room.reachable_positions()
    assert values.shape == (len(positions),)
    p, h = divmod(m.viewpoint, 8)
    assert values[p] == pytest.approx(m.score_terms()["percent"]) and np.nanmax(values) <= 100 + 1e-4
    best_heading = m.world.score.reshape(-1, 8).max(1) / m.world.s_max * 100
    assert np.all(values <= best_heading + 1e-4)
    assert f"facing {m.pose[2]:.0f}°" in s.map_caption.value and "% of best" in s.map_caption.value
    before = s.minimap.value
    s.turn_right.click()
    assert not np.allclose(m.heading_scores(), values) and s.minimap.value != before
    assert f"{m.score_terms()['percent']:.0f}%</b> of the room's best" in s.info.value


def test_snapshot_figure_draws_views_segmentation_and_map(worlds):
    s = app(worlds, human_px=64)
    fig = s.snapshot_figure()
    try:
        images = [im for ax in fig.axes for im in ax.get_images()]
        assert len(images) == 3  # agent view, human view, segmentation
        assert images[1].get_array().shape[:2] == (64, 64)
        assert any(ax.get_legend() is not None for ax in fig.axes[2:4])  # segmentation legend, map legend
        assert s.model.caption() in fig._suptitle.get_text().replace("\n", " ")
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        assert len(buf.getvalue()) > 10_000
    finally:
        plt.close(fig)


# --------------------------------------------------------------------------- policy episode, summary
def test_policy_episode_animates_with_a_delay_and_lists_every_instruction(worlds, tiny_policy, monkeypatch):
    sleeps, locked = [], []
    s = app(worlds, policy=tiny_policy, max_steps=6, policy_delay=0.4)

    def sleep(seconds):  # record the wait and whether the controls were locked meanwhile
        sleeps.append(seconds)
        locked.append(all(b.disabled for b in (*s.move_buttons.values(), s.turn_left, s.stop_button, s.reset_button)))

    monkeypatch.setattr("esd_lib.app.stepper.time.sleep", sleep)
    m = s.model
    labels = []
    m.subscribe(lambda _: labels.append(s.step_label.value))
    s.turn_right.click()  # a manual step first: the log lists only the policy's steps
    labels.clear()
    s.policy_episode_button.click()
    n = len(m.actions) - 1
    assert n >= 2, "the tiny policy must walk a few steps for this test to see the animation"
    assert m.done and len(labels) == n  # one redraw per policy step, each showing that step
    assert labels[0] == "step 2" and labels[-1].startswith(f"step {m.steps}")
    assert sleeps == [0.4] * (n - 1) and all(locked)  # no wait after the last step; no clicks meanwhile
    assert not s.reset_button.disabled and not s.room.disabled
    assert m.policy_instructions == [(t + 1, describe_action(a)) for t, a in enumerate(m.actions) if t >= 1]
    for t, text in m.policy_instructions:
        assert f"<li value='{t}'>{text}</li>" in s.policy_log.value
    s.reset_button.click()
    assert m.policy_instructions == [] and s.policy_log.value == ""


def test_policy_episode_without_delay_tells_listeners_once(worlds, tiny_policy, monkeypatch):
    monkeypatch.setattr("esd_lib.app.stepper.time.sleep", lambda _: pytest.fail("slept without a delay"))
    m = StepperModel(worlds, policy=tiny_policy, max_steps=5)
    heard = []
    m.subscribe(heard.append)
    actions = m.policy_episode(delay=0)
    assert len(heard) == 1 and m.done and len(actions) == m.steps


def test_summary_after_stop_compares_with_the_policy_from_the_same_start(worlds, tiny_policy):
    s = app(worlds, policy=tiny_policy)
    m = s.model
    start = m.viewpoint
    assert m.summary() is None and s.summary.value == ""
    s.turn_right.click()
    s.turn_right.click()
    trajectory, actions, v = list(m.trajectory), list(m.actions), m.viewpoint
    s.stop_button.click()
    summary = m.summary()
    you, policy = summary["you"], summary["policy"]
    assert summary["start"] == start and you["steps"] == 3 and you["stopped"]
    assert you["percent"] == pytest.approx(100 * m.world.score[v] / m.world.s_max)
    # the user's episode is untouched by the policy's run
    assert m.trajectory == trajectory and m.actions == actions + [STOP] and m.viewpoint == v and m.done
    w = m.room_ids.index(m.room_id)
    ref = run_episodes(tiny_policy, worlds, [[w, start]], T=m.env.max_steps, greedy=True)
    assert policy["actions"] == ref.actions[0][ref.step_mask[0]].tolist()
    assert policy["steps"] == len(policy["actions"])
    assert policy["percent"] == pytest.approx(100 * m.world.score[ref.trajectory(0)[-1]] / m.world.s_max, abs=1e-4)
    html = s.summary.value
    assert "episode over</b>: you stopped after <b>3</b> steps" in html and f"<b>{you['percent']:.0f}%</b>" in html
    assert f"<b>{policy['percent']:.0f}%</b>" in html and f"viewpoint {start}" in html
    s.reset_button.click()
    assert s.summary.value == "" and m.summary() is None


def test_summary_when_the_steps_run_out_and_without_a_policy(worlds):
    s = app(worlds, max_steps=2)
    s.turn_right.click()
    s.turn_right.click()
    assert s.model.summary()["policy"] is None
    assert "ran out of steps after <b>2</b> steps at" in s.summary.value and "policy alone" not in s.summary.value


def test_summary_says_who_took_the_steps(worlds, tiny_policy):
    s = app(worlds, policy=tiny_policy, max_steps=4)
    s.policy_episode_button.click()
    assert "episode over</b>: the policy " in s.summary.value
    s.reset_button.click()
    s.turn_right.click()
    s.policy_episode_button.click()
    assert "episode over</b>: you and the policy " in s.summary.value


def test_dense_regions_and_paragraphs_are_shown(worlds):
    import dataclasses

    from esd_lib.describers.interface import Region

    w = worlds[0]
    n = len(w.score)
    regions = [[Region((1.0, 2.0, 9.0, 12.0), "a blue chair", 0.75)] if v % 2 == 0 else [] for v in range(n)]
    dense = dataclasses.replace(w, scores=dataclasses.replace(w.scores, regions=regions))
    s = app([dense], human_px=64)
    s.model.reset(start=0)
    s.refresh()
    assert s.model.description_kind() == "regions" and s.model.regions() == regions[0]
    assert "<b>regions</b>" in s.info.value and "a blue chair 0.75" in s.info.value
    boxed = np.asarray(PILImage.open(io.BytesIO(s.human.value)))
    plain = np.asarray(PILImage.open(io.BytesIO(app([w], human_px=64).human.value)))
    assert boxed.shape == plain.shape and (boxed != plain).any()  # the box is drawn on the human view
    captions = w.scores.captions.copy()
    captions[:] = "a bathroom with a sink. there is a towel on the left."
    para = dataclasses.replace(w, scores=dataclasses.replace(w.scores, captions=captions))
    s = app([para])
    assert s.model.description_kind() == "paragraph" and "<b>paragraph</b>" in s.info.value


def test_a_session_driven_from_code_as_notebook_07_once_did(worlds, tiny_policy):
    """The self-check notebook 07 used to run headless, as one test: bad starts, a move with a
    turn, the policy's step and episode, Look around's button, STOP and reset."""
    stepper = app(worlds, policy=tiny_policy, policy_note="<b>stand-in policy</b>: tiny")
    m = stepper.model
    start_v, start_image = m.viewpoint, stepper.rgb.value
    n = m.world.num_viewpoints
    for typed in ("abc", "99999"):  # the start box says what to type instead of raising
        stepper.start.value = typed
        stepper.reset_button.click()
        assert f"enter a viewpoint 0..{n - 1}, or leave it empty for a random start" in stepper.start_note.value
        assert not stepper.out.outputs and m.viewpoint == start_v and m.steps == 0
    move = next(k for k in (1, 2, 8, 3, 7, 4, 6, 5) if m.available_moves()[k])
    stepper.turn.value = 4
    stepper.move_buttons[move].click()  # the move, then turn around: one action
    assert stepper.turn.value == 0 and stepper.start_note.value == ""
    m.rotate(4)
    assert stepper.step_label.value == "step 2"
    assert m.viewpoint != start_v and stepper.rgb.value != start_image
    action = m.policy_step()
    assert stepper.instruction.value == "policy: " + describe_action(action) and m.steps == 3
    actions = m.policy_episode(delay=0)
    assert m.done and stepper.step_label.value.startswith(f"step {m.steps}")
    assert len(m.policy_instructions) == len(actions) + 1
    assert all(f"<li value='{t}'>{text}</li>" in stepper.policy_log.value for t, text in m.policy_instructions)
    assert "episode over" in stepper.summary.value
    stepper.start.value = str(start_v)
    stepper.reset_button.click()
    stepper.look_around_button.click()  # the no-learning yardstick, played from the same start
    assert m.actions == look_around(m.world, start_v) and m.terminated
    headings = m.world.score[start_v // 8 * 8:start_v // 8 * 8 + 8]
    assert m.world.score[m.viewpoint] == headings.max()
    assert "stand-in" in stepper.policy_label.value
    stepper.reset_button.click()
    stepper.stop_button.click()
    assert "episode over" in stepper.summary.value and "after <b>1</b> step at" in stepper.summary.value
    stepper.reset_button.click()
    stepper.start.value = ""
    assert stepper.step_label.value == "step 0" and stepper.rgb.value == start_image and not m.done
    assert stepper.summary.value == "" and stepper.policy_log.value == "" and not stepper.out.outputs
