"""Be the agent: step through a room by hand (or watch a policy) and see what the score sees.

Two layers, so the logic is testable without a browser:

* :class:`~esd_lib.app.stepper.StepperModel` (in :mod:`esd_lib.app.stepper`) holds the
  episode, the trajectory and the policy state;
  its methods change the state and then tell their listeners.
* :class:`AgentStepper`, this module, is an ipywidgets app on top: a compass of move buttons
  relative to the agent, turn buttons, Stop / Reset, policy buttons, a room picker; it shows the
  agent's RGB render (enlarged, crisp pixels), a larger "human view" render of the same
  viewpoint, the segmentation with a legend, the caption, the detections, the score and its two
  terms, a mini-map, the policy's instructions and, after the episode, a summary. The pictures
  are drawn by :mod:`esd_lib.app.pictures`.

The layout wraps instead of clipping: every row is a flex row with ``flex-wrap``, and nothing
in it may shrink, so in a narrow notebook (1280 px wide with JupyterLab's file browser open) the
mini-map and the controls move below the views rather than being squashed.

Typical use in a notebook::

    from esd_lib.app.widgets import AgentStepper
    stepper = AgentStepper(worlds, policy=net, starts="test")
    stepper                    # shows the app; stepper.model.move(1) steps forward from code
    stepper.snapshot_figure()  # the same state as a plain matplotlib figure
"""
from __future__ import annotations

import functools
import html
import traceback

import ipywidgets as W

from esd_lib.agent.actions import NUM_ROTATIONS, Move, action_index
from esd_lib.app.instructions import describe_action
from esd_lib.app.pictures import (
    map_title,
    minimap_png,
    png_bytes,
    segmentation_legend_html,
    snapshot_figure,
    with_regions,
)
from esd_lib.app.stepper import StepperModel, parse_start, room_label

# Compass layout of the moves as the agent faces "up": forward-left, forward, forward-right on
# the top row, the agent itself (no move) in the middle, the back moves at the bottom.
COMPASS = ((Move.FORWARD_LEFT, Move.FORWARD, Move.FORWARD_RIGHT), (Move.LEFT, Move.NONE, Move.RIGHT),
           (Move.BACK_LEFT, Move.BACK, Move.BACK_RIGHT))
ARROWS = {0: "·", 1: "↑", 2: "↗", 3: "→", 4: "↘", 5: "↓", 6: "↙", 7: "←", 8: "↖"}
SHORT = {"forward-left": "fwd-left", "forward-right": "fwd-right", "no move": "stay"}  # labels that fit 104 px
TURN_OPTIONS = [("no turn", 0)] + [(describe_action(action_index(Move.NONE, r)), r) for r in range(1, NUM_ROTATIONS)]
CONTROLS_WIDTH = "318px"  # the compass (3 buttons of 104 px) and the rows under it
MAP_PX = 230  # width of the mini-map (drawn at 100 dpi: its 7 pt labels stay about 10 px on screen)
MAP_MAX_HEIGHT_IN = 2.4  # a deep room's map is drawn narrower rather than taller
READOUT_WIDTH = "270px"  # caption, detections, score and the episode's summary
# one line (the HTML widget's default line is 28 px)
TITLE_CSS = "line-height:1.3;font-size:13px;margin:0 0 2px;white-space:nowrap;overflow:hidden"
# Browsers smooth upscaled images by default, which blurs the small render the policy reads.
STYLE = ("<style>.esd-stepper img.esd-crisp { image-rendering: crisp-edges; image-rendering: pixelated; }"
         ".esd-stepper .esd-fixed { flex: 0 0 auto; }</style>")


def wrap_row(children, **layout) -> W.HBox:
    """A row whose children keep their size and wrap onto the next line when the width is short."""
    box = W.HBox(children, layout=W.Layout(**{"flex_flow": "row wrap", "align_items": "flex-start", **layout}))
    for child in children:
        child.add_class("esd-fixed")
    return box


def steps(n: int) -> str:
    """'<b>1</b> step', '<b>12</b> steps'."""
    return f"<b>{n}</b> step{'s' * (n != 1)}"


def error_html(text: str) -> str:
    return f"<span style='color:#b00020'>{html.escape(text)}</span>"


class AgentStepper(W.VBox):
    """The ipywidgets app over a :class:`StepperModel` (see the module docstring).

    Args:
        source: an ESDEnv, RoomWorlds, room ids or a ready StepperModel.
        policy: optional NavPolicy (or checkpoint path): adds "policy step" / "policy episode".
        image_px: side of the first-person images on screen (nearest-neighbour upscaled).
        human_px: side of the human view, rendered at that size (None: no human view).
        policy_delay: seconds between the steps of "policy episode" and "look around" (0: no animation).
        policy_note: HTML shown beside the room picker, saying which policy this is (e.g. a stand-in).
        show_map: draw the mini-map (about 0.1 s per step).
        **model_kw: passed to :class:`StepperModel` (``starts``, ``seed``, ``max_steps``, ``spec``, ...).

    Every control has a stable description and a CSS class (``esd-move-forward``,
    ``esd-turn-left``, ``esd-stop``, ``esd-reset``, ``esd-policy-step``, ``esd-rgb``, ``esd-step``,
    ...) so a browser test can find it. Errors raised in a callback appear in the ``out``
    Output widget (and a short line in red) until the next action succeeds.
    """

    def __init__(self, source, policy=None, image_px: int = 256, human_px: int | None = 256,
                 policy_delay: float = 0.4, show_map: bool = True, policy_note: str = "", **model_kw):
        super().__init__()
        self.policy_note = policy_note
        self.model = source if isinstance(source, StepperModel) else StepperModel(source, policy, **model_kw)
        self.image_px, self.human_px, self.show_map = image_px, human_px, show_map
        self.policy_delay = policy_delay
        self._syncing = False  # True while refresh() writes widget values, so observers ignore it
        self._busy = False  # True while an animated policy episode runs
        self.out = W.Output(layout=W.Layout(max_height="160px", overflow="auto", border="1px solid #ddd"))
        self.out.add_class("esd-output")
        self._build()
        self.add_class("esd-stepper")
        self.model.subscribe(lambda _: self.refresh())
        self.refresh()

    # ----------------------------------------------------------------------------- layout
    def _button(self, description, css, callback, tooltip="", width="auto") -> W.Button:
        b = W.Button(description=description, tooltip=tooltip or description, layout=W.Layout(width=width))
        b.add_class(css)
        b.on_click(self._guard(lambda _b: callback()))
        return b

    def _widget(self, cls, css, **kw):
        w = cls(**kw)
        w.add_class(css)
        return w

    def _image(self, css, px) -> W.Image:
        side = f"{px}px"  # fixed width and height, never shrunk by the row: the aspect ratio holds
        return self._widget(W.Image, css, format="png", layout=W.Layout(
            width=side, height=side, min_width=side, min_height=side, object_fit="contain"))

    def _build(self) -> None:
        self._build_controls()
        self._build_views()
        m = self.model
        policy_row = [self.policy_step_button, self.policy_episode_button] if m.policy is not None else []
        # Three rows that fit a 1280 x 800 window with JupyterLab's file browser open (the app
        # about 850 px wide and at most about 660 px tall, tests/app/test_browser.py): the room,
        # the three views, then the controls | the map | what the view gives (caption, score).
        controls = W.VBox([
            self.compass, self.turn,
            wrap_row([self.turn_left, self.turn_right, self.stop_button]),
            wrap_row([*policy_row, self.look_around_button]),
            wrap_row([self.start, self.reset_button, self.start_note], align_items="center"),
            wrap_row([self.step_label, self.instruction], align_items="center"),
        ], layout=W.Layout(width=CONTROLS_WIDTH, margin="0 12px 0 0"))
        readout = W.VBox([self.info, self.summary, self.policy_log],
                         layout=W.Layout(width=READOUT_WIDTH, max_height="300px", overflow="auto"))
        # short enough for the 256 px title: the size the policy reads when it differs from the render's
        render_px = m.world.rgb.shape[1]
        policy_px = m.policy.config.image_size if m.policy is not None else render_px
        agent_title = f"agent view ({render_px} px)" if policy_px == render_px else \
            f"agent view (policy: {policy_px} px)"
        panels = [self._panel(agent_title, self.rgb)]
        if self.human_px:
            panels.append(self._panel(f"human view ({self.human_px} px render)", self.human))
        panels.append(self._panel("segmentation (Segm. input)", self.seg, self.seg_legend))
        map_box = W.VBox([self.map_caption, self.minimap], layout=W.Layout(margin="0 12px 0 0"))
        self.children = [
            W.HTML(STYLE),
            wrap_row([self.room, self.policy_label, self.message], align_items="center"),
            wrap_row(panels),
            wrap_row([controls, map_box, readout] if self.show_map else [controls, readout]),
            self.out,
        ]

    def _panel(self, title, image, *below) -> W.VBox:
        width = f"{image.layout.width}"
        heading = W.HTML(f"<div style='{TITLE_CSS}'><b>{html.escape(title)}</b></div>", layout=W.Layout(width=width))
        return W.VBox([heading, image, *below], layout=W.Layout(margin="0 10px 4px 0"))

    def _build_controls(self) -> None:
        m = self.model
        self.move_buttons: dict[int, W.Button] = {}
        for row in COMPASS:
            for move in row:
                name = "no move" if move == Move.NONE else Move(move).label
                b = self._button(f"{ARROWS[move]} {SHORT.get(name, name)}", f"esd-move-{Move(move).label}",
                                 functools.partial(self._on_move, move), width="104px",
                                 tooltip=f"{name}, then the chosen turn" if move else
                                 "stay here and only turn (pick a turn first; no move and no turn is Stop)")
                b.add_class("esd-move")
                self.move_buttons[move] = b
        self.compass = W.GridBox(list(self.move_buttons.values()), layout=W.Layout(
            grid_template_columns="repeat(3, 104px)", grid_gap="3px", width="max-content"))
        self.turn = self._widget(W.Dropdown, "esd-turn-after-move", options=TURN_OPTIONS, value=0,
                                 description="then", layout=W.Layout(width="316px"))
        self.turn.observe(self._guard(lambda _c: self._refresh_controls()), names="value")
        self.turn_left = self._button("⟲ left 45°", "esd-turn-left", lambda: self.model.rotate(-1), "turn left 45°")
        self.turn_right = self._button("right 45° ⟳", "esd-turn-right", lambda: self.model.rotate(1), "turn right 45°")
        self.stop_button = self._button("■ Stop", "esd-stop", self.model.stop, "STOP: end the episode at this view")
        self.stop_button.button_style = "danger"
        self.start = self._widget(W.Text, "esd-start", value="", placeholder="random", description="start",
                                  layout=W.Layout(width="160px"))
        self.reset_button = self._button("↺ Reset", "esd-reset", self._on_reset,
                                         "start again: at the viewpoint typed in 'start', or a random start")
        self.start_note = self._widget(W.HTML, "esd-start-note", layout=W.Layout(max_width="300px"))
        self.policy_step_button = self._button("policy step", "esd-policy-step", self.model.policy_step,
                                               "let the policy choose one action (greedy)")
        self.policy_episode_button = self._button("policy episode", "esd-policy-episode", self._on_policy_episode,
                                                  "let the policy act until it stops or runs out of steps")
        self.look_around_button = self._button(
            "look around", "esd-look-around", self._on_look_around,
            "the no-learning yardstick from here: turn through the 8 headings, face the best view seen, STOP")
        self.policy_label = self._widget(W.HTML, "esd-policy-label", value=self.policy_note)
        self.room = self._widget(W.Dropdown, "esd-room", options=self._room_options(), value=m.room_id,
                                 description="room", layout=W.Layout(width="320px"))
        self.room.observe(self._guard(self._on_room), names="value")

    def _room_options(self) -> list[tuple[str, str]]:
        return [(room_label(w), w.room_id) for w in self.model.worlds]

    def _build_views(self) -> None:
        self.rgb = self._image("esd-rgb", self.image_px)
        self.rgb.add_class("esd-crisp")
        self.human = self._image("esd-human-view", self.human_px or self.image_px)
        self.seg = self._image("esd-segmentation", self.image_px)
        self.seg.add_class("esd-crisp")
        self.seg_legend = self._widget(W.HTML, "esd-segmentation-legend", layout=W.Layout(width=f"{self.image_px}px"))
        self.minimap = self._widget(W.Image, "esd-minimap", format="png", layout=W.Layout(width=f"{MAP_PX}px"))
        self.map_caption = self._widget(W.HTML, "esd-map-caption", layout=W.Layout(width=f"{MAP_PX}px"))
        self.step_label = self._widget(W.Label, "esd-step")
        self.instruction = self._widget(W.Label, "esd-instruction", layout=W.Layout(margin="0 0 0 16px"))
        self.policy_log = self._widget(W.HTML, "esd-policy-log")
        self.info = self._widget(W.HTML, "esd-info")
        self.summary = self._widget(W.HTML, "esd-summary")
        self.message = self._widget(W.HTML, "esd-message")

    # ----------------------------------------------------------------------------- callbacks
    def _guard(self, fn):
        """Wrap a callback: its prints and, on an exception, the traceback go to ``self.out``.

        Old errors are cleared first, so after a successful action no traceback is left over.
        """
        @functools.wraps(fn)
        def handler(*args):
            self.out.outputs = ()
            self.message.value = self.start_note.value = ""

            @self.out.capture()
            def run():
                try:
                    fn(*args)
                except Exception as err:  # shown to the person clicking, not lost in the kernel log
                    self.out.append_stderr(traceback.format_exc())
                    self.message.value = error_html(f"{type(err).__name__}: {err}")
                    try:  # the view may be half updated: redraw it from the model
                        self.refresh()
                    except Exception:
                        self.out.append_stderr(traceback.format_exc())
            run()
        return handler

    def _on_move(self, move: int) -> None:
        self.model.move(move, self.turn.value)
        self.turn.value = 0  # a turn is chosen for one move, not for every move after it

    def _on_reset(self) -> None:
        try:
            start = parse_start(self.start.value, self.model.world.num_viewpoints)
        except ValueError as err:  # a typing slip, not a bug: say what to type, no traceback
            self.start_note.value = error_html(str(err))
            return
        self.model.reset(start=start)

    def _busy_while(self, work, message: str = "") -> None:
        """Run ``work()`` with the controls disabled (clicks made meanwhile are not queued up for
        after it) and ``message`` shown beside the room picker."""
        self._busy = True
        self.message.value = message
        self._refresh_controls()
        try:
            work()
        finally:
            self._busy = False
            self.message.value = ""
            self._refresh_controls()

    def _on_policy_episode(self) -> None:
        """The policy's episode, one step every ``policy_delay`` s."""
        self._busy_while(lambda: self.model.policy_episode(delay=self.policy_delay))

    def _on_look_around(self) -> None:
        """Look around from the current view, one step every ``policy_delay`` s."""
        self._busy_while(lambda: self.model.look_around_episode(delay=self.policy_delay))

    def _on_room(self, change) -> None:
        if not self._syncing and change["new"] != self.model.room_id:
            # a first visit renders the room's human views and maps: say so while it works
            self._busy_while(lambda: self.model.pick_room(change["new"]),
                             f"<i>loading room {html.escape(change['new'])} …</i>")

    # ----------------------------------------------------------------------------- drawing
    def _refresh_controls(self) -> None:
        m = self.model
        free = m.available_moves()
        halted = m.done or self._busy
        for move, b in self.move_buttons.items():
            b.disabled = halted or not free[move] or (move == Move.NONE and self.turn.value == 0)
        for b in (self.turn_left, self.turn_right, self.stop_button):
            b.disabled = halted
        for b in (self.policy_step_button, self.policy_episode_button):
            b.disabled = halted or m.policy is None
        self.look_around_button.disabled = halted
        self.reset_button.disabled = self.room.disabled = self.start.disabled = self._busy

    def refresh(self) -> None:
        """Redraw everything from the model."""
        m = self.model
        self._syncing = True
        try:
            self.room.value = m.room_id
        finally:
            self._syncing = False
        self._refresh_controls()
        self.rgb.value = png_bytes(m.rgb(), self.image_px)
        if self.human_px:  # a dense describer's regions are drawn on the larger view
            regions, view_px = m.regions(), m.rgb().shape[0]
            self.human.value = (with_regions(m.human_view(self.human_px), regions, view_px, self.human_px)
                                if regions else png_bytes(m.human_view(self.human_px)))
        self.seg.value = png_bytes(m.segmentation(), self.image_px)
        self.seg_legend.value = segmentation_legend_html(m.classes_in_view())
        if self.show_map:
            self.minimap.value = minimap_png(m, width_in=MAP_PX / 100, max_height_in=MAP_MAX_HEIGHT_IN, title=m.room_id)
            self.map_caption.value = (f"<div style='line-height:1.3;font-size:12px;margin:0 0 2px' "
                                      f"title='{html.escape(map_title(m))}'><b>map</b>: % of s<sub>max</sub>, "
                                      f"facing {m.pose[2]:.0f}°</div>")
        state = " (stopped)" if m.terminated else f" (out of steps, T = {m.env.max_steps})" if m.truncated else ""
        self.step_label.value = f"step {m.steps}{state}"
        self.instruction.value = f"policy: {m.last_instruction}" if m.last_instruction else ""
        self.policy_log.value = self._policy_log_html()
        self.info.value = self._info_html()
        self.summary.value = self._summary_html()

    def _policy_log_html(self) -> str:
        """Every instruction the policy gave in this episode, numbered by the step it took."""
        log = self.model.policy_instructions
        if not log:
            return ""
        items = "".join(f"<li value='{t}'>{html.escape(text)}</li>" for t, text in log)
        return (f"<div style='font-size:13px;line-height:1.45;max-height:130px;overflow:auto'>"
                f"<b>the policy's instructions</b> "
                f"({len(log)} step{'s' * (len(log) != 1)}, numbered by step)<ol style='margin:2px 0'>"
                f"{items}</ol></div>")

    def _info_html(self) -> str:
        m = self.model
        t = m.score_terms()
        x, z, h = m.pose
        dets = ", ".join(f"{html.escape(label)} {conf:.2f}" for label, conf in m.detections()) or "none"
        return (
            f"<div style='font-size:13px;line-height:1.5'>"
            f"{self._description_html()}<br>"
            f"<b>detections</b> O(I): {dets}<br>"
            f"<b>score</b> = sim + &lambda;|O|/N = {t['sim']:.3f} + {t['richness']:.3f} = <b>{t['score']:.3f}</b> "
            f"= <b>{t['percent']:.0f}%</b> of the room's best s<sub>max</sub> = {t['s_max']:.3f} (the star on the "
            f"map; |O| = {t['objects']} object word{'s' * (t['objects'] != 1)})<br>"
            f"<span style='color:#555'>viewpoint {m.viewpoint} at x = {x:.2f}, z = {z:.2f} m, heading {h:.0f}°; "
            f"last reward {m.last_reward:+.3f}</span></div>"
        )

    def _description_html(self) -> str:
        """U(I) as the describer gave it: a caption, a paragraph, or regions with their confidences."""
        m = self.model
        kind = m.description_kind()
        if kind == "regions":
            items = ", ".join(f"{html.escape(text)} {conf:.2f}" for _, text, conf in m.regions()) or "none"
            return (f"<b>regions</b> U(I) (phrase and confidence C; boxes on the human view): "
                    f"<i class='esd-caption'>{items}</i>")
        return f"<b>{kind}</b> U(I): <i class='esd-caption'>{html.escape(m.caption())}</i>"

    def _summary_html(self) -> str:
        """After Stop or the last step: your steps and score, and the policy's from your start."""
        s = self.model.summary()
        if s is None:
            return ""
        you, policy = s["you"], s["policy"]
        by_policy = len(self.model.policy_instructions)
        who = "you" if by_policy == 0 else "the policy" if by_policy == you["steps"] else "you and the policy"
        how = "stopped" if you["stopped"] else "ran out of steps"
        lines = [f"<b>episode over</b>: {who} {how} after {steps(you['steps'])} at score {you['score']:.3f} "
                 f"= <b>{you['percent']:.0f}%</b> of s<sub>max</sub> {you['s_max']:.3f}."]
        if policy is not None:
            how = "stops" if policy["stopped"] else "runs out of steps"
            lines.append(f"The policy alone from the same start (viewpoint {s['start']}) {how} after "
                         f"{steps(policy['steps'])} at score {policy['score']:.3f} = "
                         f"<b>{policy['percent']:.0f}%</b> of s<sub>max</sub>.")
        box = "font-size:13px;line-height:1.45;border-left:4px solid #1f5fd6;padding:4px 8px;background:#f2f6fd"
        return f"<div style='{box}'>" + " ".join(lines) + " Reset to try again.</div>"

    def snapshot_figure(self):
        """The app's current state as one matplotlib figure (for a static copy of the notebook)."""
        return snapshot_figure(self.model, human_px=self.human_px or 256)
