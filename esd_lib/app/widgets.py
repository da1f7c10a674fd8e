"""Be the agent: step through a room by hand (or watch a policy) and see what the score sees.

Two layers, so the logic is testable without a browser:

* :class:`~esd_lib.app.stepper.StepperModel` (in :mod:`esd_lib.app.stepper`) holds the
  episode, the trajectory and the policy state;
  its methods change the state and then tell their listeners.
* :class:`AgentStepper`, this module, is an ipywidgets app on top: a compass of move buttons
  relative to the agent, turn buttons, Stop / Reset, policy buttons, a room picker; it shows the
  first-person RGB and segmentation, the caption, the detections, the score and its two terms, a
  mini-map and the instruction a person would hear for the last policy step. The picture helpers
  :func:`png_bytes` and :func:`minimap_png` are here too.

Typical use in a notebook::

    from esd_lib.app.widgets import AgentStepper
    stepper = AgentStepper(worlds, policy=net, starts="test")
    stepper            # shows the app; stepper.model.move(1) steps forward from code
"""
from __future__ import annotations

import functools
import html
import io
import traceback

import ipywidgets as W
import matplotlib.pyplot as plt
import numpy as np
from PIL import Image as PILImage

from esd_lib.agent.actions import NUM_ROTATIONS, Move, action_index
from esd_lib.app.instructions import describe_action
from esd_lib.app.plots import best_per_position, plot_room_map
from esd_lib.app.stepper import StepperModel

# Compass layout of the moves as the agent faces "up": forward-left, forward, forward-right on
# the top row, the agent itself (no move) in the middle, the back moves at the bottom.
COMPASS = ((Move.FORWARD_LEFT, Move.FORWARD, Move.FORWARD_RIGHT), (Move.LEFT, Move.NONE, Move.RIGHT),
           (Move.BACK_LEFT, Move.BACK, Move.BACK_RIGHT))
ARROWS = {0: "·", 1: "↑", 2: "↗", 3: "→", 4: "↘", 5: "↓", 6: "↙", 7: "←", 8: "↖"}
TURN_OPTIONS = [("no turn", 0)] + [(describe_action(action_index(Move.NONE, r)), r) for r in range(1, NUM_ROTATIONS)]


# --------------------------------------------------------------------------- pictures


def png_bytes(image: np.ndarray, size: int | None = None) -> bytes:
    """PNG of a uint8 (H, W, 3) image, upscaled with nearest neighbour to ``size`` px (crisp pixels)."""
    img = PILImage.fromarray(np.ascontiguousarray(image))
    if size is not None and img.size != (size, size):
        img = img.resize((size, size), PILImage.NEAREST)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def minimap_png(model: StepperModel, width_in: float = 3.6, dpi: int = 100) -> bytes:
    """The room from above: best score per position as a heatmap, the trajectory so far (red),
    the current pose (blue arrow) and the best viewpoint (star)."""
    world, room = model.world, model.world.room
    # the colour bar takes about a fifth of the width; the rest keeps the room's aspect ratio
    fig, ax = plt.subplots(figsize=(width_in, 0.8 * width_in * room.depth / room.width + 0.5))
    try:
        traj = world.viewpoint(np.asarray(model.trajectory))
        plot_room_map(room, ax=ax, values=best_per_position(world.score), trajectory=traj,
                      best=world.viewpoint(world.best), label_objects=False,
                      title=f"{room.room_id}: best score per position", colorbar_label="best score")
        x, z, h = model.pose
        ax.scatter([x], [z], s=70, c="#1f5fd6", edgecolors="white", zorder=9)
        ax.arrow(x, z, 0.35 * np.sin(np.radians(h)), 0.35 * np.cos(np.radians(h)), head_width=0.12,
                 color="#1f5fd6", zorder=10, length_includes_head=True)
        ax.title.set_fontsize(8)
        ax.tick_params(labelsize=6)
        ax.xaxis.label.set_fontsize(7)
        ax.yaxis.label.set_fontsize(7)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        return buf.getvalue()
    finally:
        plt.close(fig)  # never left for the notebook's inline backend to show


# --------------------------------------------------------------------------- the app


class AgentStepper(W.VBox):
    """The ipywidgets app over a :class:`StepperModel` (see the module docstring).

    Args:
        source: an ESDEnv, RoomWorlds, room ids or a ready StepperModel.
        policy: optional NavPolicy (or checkpoint path): adds "policy step" / "policy episode".
        image_px: side of the first-person images on screen (nearest-neighbour upscaled).
        show_map: draw the mini-map (about 0.1 s per step).
        **model_kw: passed to :class:`StepperModel` (``starts``, ``seed``, ``max_steps``, ...).

    Every control has a stable description and a CSS class (``esd-move-forward``,
    ``esd-turn-left``, ``esd-stop``, ``esd-reset``, ``esd-policy-step``, ``esd-rgb``, ``esd-step``,
    ...) so a browser test can find it. Errors raised in a callback appear in the ``out``
    Output widget (and a short line in red), not lost in the kernel log.
    """

    def __init__(self, source, policy=None, image_px: int = 192, show_map: bool = True, **model_kw):
        super().__init__()
        self.model = source if isinstance(source, StepperModel) else StepperModel(source, policy, **model_kw)
        self.image_px, self.show_map = image_px, show_map
        self._syncing = False  # True while refresh() writes widget values, so observers ignore it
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

    def _build(self) -> None:
        m = self.model
        self.move_buttons: dict[int, W.Button] = {}
        cells = []
        for row in COMPASS:
            for move in row:
                name = "no move" if move == Move.NONE else Move(move).label
                b = self._button(f"{ARROWS[move]} {name}", f"esd-move-{Move(move).label}",
                                 functools.partial(self._on_move, move), width="132px",
                                 tooltip=f"{name}, then the chosen turn" if move else
                                 "stay here and only turn (pick a turn first; no move and no turn is Stop)")
                b.add_class("esd-move")
                self.move_buttons[move] = b
                cells.append(b)
        compass = W.GridBox(cells, layout=W.Layout(grid_template_columns="repeat(3, 136px)", grid_gap="3px"))
        self.turn = W.Dropdown(options=TURN_OPTIONS, value=0, description="then", layout=W.Layout(width="240px"))
        self.turn.add_class("esd-turn-after-move")
        self.turn.observe(self._guard(lambda _c: self._refresh_controls()), names="value")
        self.turn_left = self._button("⟲ turn left 45°", "esd-turn-left", lambda: self.model.rotate(-1))
        self.turn_right = self._button("turn right 45° ⟳", "esd-turn-right", lambda: self.model.rotate(1))
        self.stop_button = self._button("■ Stop", "esd-stop", self.model.stop, "STOP: end the episode at this view")
        self.stop_button.button_style = "danger"
        self.start = W.Text(value="", placeholder="random", description="start", layout=W.Layout(width="160px"))
        self.start.add_class("esd-start")
        self.reset_button = self._button("↺ Reset", "esd-reset", self._on_reset,
                                         "start again: at the viewpoint typed in 'start', or a random start")
        self.policy_step_button = self._button("policy step", "esd-policy-step", self.model.policy_step,
                                               "let the policy choose one action (greedy)")
        self.policy_episode_button = self._button("policy episode", "esd-policy-episode", self.model.policy_episode,
                                                  "let the policy act until it stops or runs out of steps")
        self.room = W.Dropdown(options=m.room_ids, value=m.room_id, description="room", layout=W.Layout(width="220px"))
        self.room.add_class("esd-room")
        self.room.observe(self._guard(self._on_room), names="value")

        px = f"{self.image_px}px"
        self.rgb = W.Image(format="png", layout=W.Layout(width=px, height=px))
        self.rgb.add_class("esd-rgb")
        self.seg = W.Image(format="png", layout=W.Layout(width=px, height=px))
        self.seg.add_class("esd-segmentation")
        self.minimap = W.Image(format="png", layout=W.Layout(width="340px"))
        self.minimap.add_class("esd-minimap")
        self.step_label = W.Label()
        self.step_label.add_class("esd-step")
        self.instruction = W.Label(layout=W.Layout(margin="0 0 0 16px"))
        self.instruction.add_class("esd-instruction")
        self.info = W.HTML()
        self.info.add_class("esd-info")
        self.message = W.HTML()
        self.message.add_class("esd-message")

        policy_row = [self.policy_step_button, self.policy_episode_button] if m.policy is not None else []
        controls = W.VBox([
            W.HTML("<b>move</b> (relative to where you face)"), compass, self.turn,
            W.HBox([self.turn_left, self.turn_right]), W.HBox([self.stop_button, *policy_row]),
            W.HBox([self.start, self.reset_button]),
        ], layout=W.Layout(margin="0 12px"))
        views = W.VBox([
            W.HBox([W.VBox([W.HTML("<b>first person</b>"), self.rgb]),
                    W.VBox([W.HTML("<b>segmentation</b>"), self.seg])]),
            W.HBox([self.step_label, self.instruction]),
        ])
        self.children = [
            W.HBox([self.room, self.message]),
            W.HBox([views, controls, self.minimap] if self.show_map else [views, controls],
                   layout=W.Layout(align_items="flex-start")),
            self.info, self.out,
        ]

    # ----------------------------------------------------------------------------- callbacks
    def _guard(self, fn):
        """Wrap a callback: its prints and, on an exception, the traceback go to ``self.out``."""
        @functools.wraps(fn)
        def handler(*args):
            @self.out.capture()
            def run():
                try:
                    fn(*args)
                    self.message.value = ""
                except Exception as err:  # shown to the person clicking, not lost in the kernel log
                    self.out.append_stderr(traceback.format_exc())
                    self.message.value = (f"<span style='color:#b00020'>{type(err).__name__}: "
                                          f"{html.escape(str(err))}</span>")
                    try:  # the view may be half updated: redraw it from the model
                        self.refresh()
                    except Exception:
                        self.out.append_stderr(traceback.format_exc())
            run()
        return handler

    def _on_move(self, move: int) -> None:
        self.model.move(move, self.turn.value)

    def _on_reset(self) -> None:
        text = self.start.value.strip()
        self.model.reset(start=int(text) if text else None)

    def _on_room(self, change) -> None:
        if not self._syncing and change["new"] != self.model.room_id:
            self.model.pick_room(change["new"])

    # ----------------------------------------------------------------------------- drawing
    def _refresh_controls(self) -> None:
        m = self.model
        free = m.available_moves()
        for move, b in self.move_buttons.items():
            b.disabled = m.done or not free[move] or (move == Move.NONE and self.turn.value == 0)
        for b in (self.turn_left, self.turn_right, self.stop_button):
            b.disabled = m.done
        for b in (self.policy_step_button, self.policy_episode_button):
            b.disabled = m.done or m.policy is None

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
        self.seg.value = png_bytes(m.segmentation(), self.image_px)
        if self.show_map:
            self.minimap.value = minimap_png(m)
        state = " (stopped)" if m.terminated else f" (out of steps, T = {m.env.max_steps})" if m.truncated else ""
        self.step_label.value = f"step {m.steps}{state}"
        self.instruction.value = f"policy: {m.last_instruction}" if m.last_instruction else ""
        self.info.value = self._info_html()

    def _info_html(self) -> str:
        m = self.model
        t = m.score_terms()
        x, z, h = m.pose
        dets = ", ".join(f"{html.escape(label)} {conf:.2f}" for label, conf in m.detections()) or "none"
        return (
            f"<div style='font-size:13px;line-height:1.5'>"
            f"<b>caption</b> U(I): <i class='esd-caption'>{html.escape(m.caption())}</i><br>"
            f"<b>detections</b> O(I): {dets}<br>"
            f"<b>score</b> = sim + &lambda;|O|/N = {t['sim']:.3f} + {t['richness']:.3f} = <b>{t['score']:.3f}</b> "
            f"(|O| = {t['objects']} object words; room's s<sub>max</sub> = {t['s_max']:.3f}, the star on the map)<br>"
            f"<span style='color:#555'>viewpoint {m.viewpoint} at x = {x:.2f}, z = {z:.2f} m, heading {h:.0f}°; "
            f"last reward {m.last_reward:+.3f}</span></div>"
        )
