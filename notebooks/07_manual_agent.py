# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 07 · Be the agent: step through an unseen room by hand
#
# room → viewpoints → renders → descriptions and detections → scores → demonstrations → **policy → episodes**
#
# The policies of notebooks 04 and 05 look at a first-person view, read its caption and pick one of
# 72 actions. Here you take their place in a val/test room, with the same observations and the
# same action space, and you can hand over to the trained policy at any point.
#
# **The controls**
#
# * **The compass** (3 × 3 buttons) moves 0.25 m *relative to where the agent faces*: the top row is
#   forward-left, forward, forward-right, the bottom row the moves backwards. A move that would
#   leave the floor, hit furniture or cut a corner is not in $\mathcal{A}_t$: its button is greyed
#   out. The menu **then** adds a turn after the move, so a click is one of the paper's actions
#   $a = (m, r) \in \mathcal{A}_M \times \mathcal{A}_R$; it goes back to "no turn" after each move.
#   The middle button (no move) only turns.
# * **turn left / right 45°** turn on the spot; turning is always possible.
# * **Stop** ends the episode where you stand (the paper's SoL is the score of this view). The
#   buttons stay disabled until **Reset**, which starts again at the viewpoint typed into *start*
#   (a number from 0 to the room's number of viewpoints minus one) or, left empty, at a random
#   test start. An episode also ends after `max_steps` steps (the parameters cell; the paper's $T$).
#   When it ends, a summary gives your steps, your score as a share of the room's best, and what
#   the loaded policy reaches on its own from your start.
# * **policy step** lets the loaded policy choose one action (greedy); **policy episode** lets it act
#   until it stops, one step every `step_delay` seconds. Its LSTM has seen every step of the
#   episode, yours included. The list under the views is every instruction a person would hear
#   for the policy's steps.
# * **room** switches to another val/test room of the preset (each labelled with its category).
#
# **The panels**: the agent's view $\boldsymbol I_t$, the render its observations are made from
# (small, shown enlarged with its pixels; when the policy reads it resized to fewer pixels, the
# panel's title gives the policy's size), a larger *human view* of the same viewpoint rendered
# by the same renderer and camera, and the class segmentation $\tilde{\boldsymbol I}_t$ with a legend of the classes in view. Below: the
# caption $\mathcal{U}(\boldsymbol I_t)$, the detections $\mathcal{O}(\boldsymbol I_t)$ with their confidences,
# and the score the agent is judged by,
#
# $$\mathrm{score}(\boldsymbol I) = \mathrm{sim}(\boldsymbol I, \mathcal{U}(\boldsymbol I)) + \lambda \frac{|\mathcal{O}(\boldsymbol I)|}{N},$$
#
# split into its two terms and given as a share of the room's best score $s_{\max}$. The
# mini-map colours every reachable position by the score you would get there **facing the heading
# you face now**, as a share of $s_{\max}$ on a fixed 0–100 % scale, so turning on the spot repaints
# it; red is your path, the blue arrow your pose, the star the room's best viewpoint. Errors
# raised by a button show up in the box at the bottom until the next action succeeds.

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"
room_id = None      # which val/test room of the preset to open first (None: the first one)
max_steps = 40      # T: steps before an episode is cut off (40 in the paper)
step_delay = 0.4    # seconds between the steps of "policy episode" (0: no animation)
human_px = 256      # side of the human view render in pixels

# %%
import dataclasses
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import display

from esd_lib.agent.demonstrations import load_demonstrations
from esd_lib.agent.policy import load_policy
from esd_lib.app.plots import use_style
from esd_lib.app.widgets import AgentStepper
from esd_lib.config import load_config
from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.pipeline import best_checkpoint, load_worlds, make_describer, run_folder
from esd_lib.train.il import train_il

config = load_config(preset, overrides)
run_dir = run_folder(run_dir)
torch.set_num_threads(1)  # one policy step at a time: more threads only contend on a shared machine
use_style()
describer = make_describer(config)
test_rooms = list(config.rooms("valtest"))
room_id = room_id or test_rooms[0]
assert room_id in test_rooms, \
    f"{room_id} is not a val/test room of preset {config.name}: {test_rooms}"
start = time.perf_counter()
worlds = load_worlds(config, "valtest", describer)
print(f"{len(worlds)} val/test rooms of preset {config.name} "
      f"({time.perf_counter() - start:.1f} s): "
      + ", ".join(f"{w.room_id} ({w.num_viewpoints} viewpoints, s_max {w.s_max:.3f})"
                  for w in worlds))

# %% [markdown]
# ## The policy
#
# The paper-recipe IL+RL checkpoint of notebook 05 (method "IL+RL (RGB+Segm.)": REINFORCE with the
# paper's SGD and moving-average baseline, not the "entropy + Adam" variant, which has a folder of
# its own) of the run's first seed when this run has one, else its IL (RGB+Segm.) checkpoint.
# Without any, a *stand-in* is trained here: a tiny imitation-learning policy (2 epochs on the
# preset's demonstrations; from an empty cache the train rooms are rendered and scored first, each
# step with its own progress bar and time estimate). It will not be good, the app labels it as a
# stand-in, and the buttons work the same; run notebooks 04–05 (or `reproduce`) for the trained one.

# %%
PAPER_RECIPE = "IL+RL (RGB+Segm.)"


def find_checkpoint(run_dir: Path):
    ("""(method, checkpoint) of the run's first seed: the paper-recipe IL+RL policy, else """
     """IL (RGB+Segm.), else None.""")
    for method in (PAPER_RECIPE, "IL (RGB+Segm.)"):
        try:
            return method, best_checkpoint(run_dir, method, config.seeds[0])
        except FileNotFoundError:
            continue
    return None, None


method, checkpoint = find_checkpoint(run_dir)
if checkpoint is None:
    method = "tiny IL (trained here)"
    # outside checkpoints/: not mistaken for a method
    tiny_dir = run_dir / "manual_agent" / "tiny_il"
    train_worlds = load_worlds(config, "train", describer)
    demos = load_demonstrations(train_worlds, config.demos)
    tiny = dataclasses.replace(config.il, epochs=2, batch_trajectories=50, progress=True)
    _, history = train_il(train_worlds, demos, [], np.zeros((0, 2), np.int64), tiny,
                          run_dir=tiny_dir, policy=dataclasses.replace(config.policy, hidden=64))
    print(f"no checkpoint under {run_dir / 'checkpoints'}: trained a tiny IL policy, loss "
          f"{history['train_loss'][0]:.3f} -> {history['train_loss'][-1]:.3f}")
    checkpoint = tiny_dir / "best.pt"
elif method == PAPER_RECIPE:
    # check the file's own record: trained with the paper's recipe (config.rl)
    recipe = load_checkpoint(checkpoint)[1]["rl_config"]
    keys = ("optimizer", "lr", "entropy_coef", "episodes_per_update", "baseline_decay")
    paper = {k: getattr(config.rl, k) for k in keys}
    assert {k: recipe[k] for k in keys} == paper, \
        f"{checkpoint} was trained with {recipe}, not this run's paper recipe {paper} " \
        f"(same overrides as notebook 05?)"
    print("RL recipe of the checkpoint:", ", ".join(f"{k} {recipe[k]}" for k in keys))
policy = load_policy(checkpoint, device="cpu")
print(f"policy: {method}, {checkpoint.relative_to(run_dir)} "
      f"({policy.config.variant}, {policy.config.image_size} px)")
stand_in = method.startswith("tiny")
# one short line: it stays beside the room picker (a longer one wraps and pushes the app past
# 660 px)
policy_note = ("<b style='color:#b00020'>stand-in policy</b>: "
               "a tiny IL (run 04–05 for the trained one)" if stand_in else
               f"policy: <b>{method}</b>, seed {config.seeds[0]} "
               f"({policy.config.image_size} px input)")

# %% [markdown]
# ## Your turn
#
# Try to find the star before the policy does: which views make the captioner name what the
# detector sees, and which only earn a caption of walls and floor? Press **Stop** when you think you are there,
# and compare with the policy in the summary.

# %%
stepper = AgentStepper(worlds, policy=policy, starts="test", seed=0, max_steps=max_steps,
                       spec=config.render, human_px=human_px, policy_delay=step_delay,
                       policy_note=policy_note)
stepper.model.pick_room(room_id)
display(stepper)

# %% [markdown]
# Where the app cannot run (a static copy of this notebook, e.g. on a code host), here is its
# state when it opened, as a plain figure: the agent's view, the human view, the segmentation with
# its legend and the map.

# %%
fig = stepper.snapshot_figure()
plt.show()

# %% [markdown]
# ## Driving the app from code
#
# The app's logic lives in `stepper.model`, and its buttons can be clicked from code: here one move
# with a turn, then the policy to the end, then Look around's button from the same start. (The full
# behaviour of every button is checked by `tests/app/test_widgets.py`, outside the notebook.)
# Afterwards the app goes back to its start, ready for you.

# %%
m = stepper.model
start_v = m.viewpoint
move = next(k for k in (1, 2, 8, 3, 7, 4, 6, 5) if m.available_moves()[k])  # forward if possible
stepper.turn.value = 4
clicked = time.perf_counter()
stepper.move_buttons[move].click()  # the move, then turn around: one action
click_s = time.perf_counter() - clicked
actions = m.policy_episode(delay=0)  # the button waits step_delay between steps; no need here
summary = m.summary()
print(f"after 1 manual step the policy took {len(actions)} step(s) and ended at "
      f"{summary['you']['percent']:.0f}% of s_max ({summary['you']['score']:.3f} of "
      f"{m.world.s_max:.3f}): {m.caption()!r}; alone from the same start it reaches "
      f"{summary['policy']['percent']:.0f}% in {summary['policy']['steps']} step(s)")
print(f"one click (a move and a turn) redraws the app in {click_s:.2f} s, "
      f"the {human_px} px human view included")
stepper.start.value = str(start_v)
stepper.reset_button.click()
stepper.policy_delay, delay = 0, stepper.policy_delay  # the button animates; not needed headless
stepper.look_around_button.click()  # the no-learning yardstick, played from the same start
stepper.policy_delay = delay
print(f"look around from viewpoint {start_v}: {len(m.actions)} actions, ends at "
      f"{m.world.score[m.viewpoint] / m.world.s_max:.0%} of s_max")
assert ("stand-in" in stepper.policy_label.value) == stand_in, \
    "the app must say when its policy is a stand-in"
stepper.reset_button.click()
stepper.start.value = ""
print("the app is back at its start, ready for you")

# %% [markdown]
# ## How much the heading matters
#
# The map shows one heading at a time. Over all positions of the room, how far apart are the best
# and the worst of the 8 headings of one position?

# %%
by_heading = m.world.score.reshape(-1, 8) / m.world.s_max  # (positions, headings), share of s_max
spread = by_heading.max(1) - by_heading.min(1)
print(f"{m.room_id}: the best and the worst of the 8 headings of a position differ by "
      f"{np.median(spread):.0%} of s_max at the median position, by {spread.max():.0%} at most")

# %% [markdown]
# ## Takeaway
#
# The policy decides from a small, coarse view and a caption of it; the human view shows how much
# more a person sees from the same viewpoint. Where you stand is only half of a viewpoint: the
# spread printed above is how much the score can change by turning on the spot, which is why the
# map shows the score of the heading you face, and why "turn" is part of every action. The summary
# after Stop says, for your start, whether you or the policy got closer to the room's best.
#
# ## Exercises
#
# Each exercise ends in a code cell: put your answer in place of `None` and run it. The check
# computes the expected answer from the library and this run's data and prints **right** or
# **not yet**, with why and a hint (`hint("NN.k")` prints a nudge, more each call). Solutions:
# `notebooks/solutions/07_manual_agent.py`.
#
# **1.** Play an episode from a random start (Reset with the start box empty) and Stop where you
# think the view is best: what share of $s_{\max}$ did you reach (the summary says it, beside the
# policy's)? Where did you disagree with the score, and what did the caption say there?

# %%
from esd_lib.app.exercises import check, hint  # noqa: F401 -- hint is for the student

answer = None  # a float: your final score / s_max
check("07.1", answer, model=stepper.model)

# %% [markdown]
# **2.** Give the policy less time: does it stop on its own within `max_steps = 10` from the app's
# current start (set `max_steps = 10` in the parameters cell, re-run, and run **policy episode**
# from that start to see it), or is it cut off?

# %%
answer = None  # True (it stops on its own) or False (it is cut off)
check("07.2", answer, policy=policy, worlds=m.worlds, start=[m.worlds.index(m.world), m.viewpoint])

# %% [markdown]
# **3.** Use the map: find the position of this room whose 8 headings differ most (best minus worst
# score), walk there and compare its best and worst headings in the human view. What does the
# caption name in one and miss in the other?

# %%
answer = None  # a position index of m.world
check("07.3", answer, world=m.world)

# %% [markdown]
# **4.** Write the colours of the score maps of notebooks 02 to 06: `colours(world) -> (P,)`, the
# best heading's score over $s_{max}$ at each position.

# %%
answer = None  # a function colours(world)
check("07.4", answer, world=m.world)
