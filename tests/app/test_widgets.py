"""The manual-agent app, driven through Button.click() (ipywidgets fires handlers without a browser)."""
import numpy as np
import pytest
import torch

from esd_lib.agent.actions import NUM_MOVES, STOP, Move, action_index
from esd_lib.agent.env import ESDEnv
from esd_lib.agent.episodes import run_episodes
from esd_lib.agent.policy import NavPolicy, PolicyConfig
from esd_lib.agent.splits import start_viewpoints
from esd_lib.app.instructions import describe_action
from esd_lib.app.stepper import StepperModel
from esd_lib.app.widgets import AgentStepper

from worlds import stand_in_world

torch.set_num_threads(1)
ROOMS = ("FloorPlan426", "FloorPlan427")  # val/test rooms: they have val and test starts


@pytest.fixture(scope="module")
def worlds():
    return [stand_in_world(r, size=16) for r in ROOMS]


@pytest.fixture(scope="module")
def tiny_policy():
    torch.manual_seed(0)
    return NavPolicy(PolicyConfig(image_size=16, widths=(8, 8, 8, 8), bow_embed=8, action_embed=4, hidden=16)).eval()


def app(worlds, **kw):
    kw.setdefault("show_map", False)  # the mini-map costs ~0.1 s a redraw; one test checks it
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
    assert "ValueError" in s.message.value and m.steps == 0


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
    assert s.model.env is env and list(s.room.options) == list(ROOMS)
    assert s.model.viewpoint in set(start_viewpoints(env.world.room, "val").tolist())


def test_info_panel_shows_caption_detections_and_score_terms(worlds):
    s = app(worlds)
    m = s.model
    t = m.score_terms()
    assert abs(t["sim"] + t["richness"] - t["score"]) < 1e-5
    assert m.caption() in s.info.value and f"{t['score']:.3f}" in s.info.value
    assert "detections" in s.info.value and "sim + &lambda;|O|/N" in s.info.value
