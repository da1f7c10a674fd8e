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
#   $a = (m, r) \in \mathcal{A}_M \times \mathcal{A}_R$; the middle button (no move) only turns.
# * **turn left / right 45°** turn on the spot; turning is always possible.
# * **Stop** ends the episode where you stand (the paper's SoL is the score of this view). The
#   buttons stay disabled until **Reset**, which starts again at the viewpoint typed into *start*
#   or at a random test start. An episode also ends after $T = 40$ steps.
# * **policy step** lets the loaded policy choose one action (greedy); **policy episode** lets it act
#   until it stops. Its LSTM has seen every step of the episode, yours included. The line next to
#   the step counter is the instruction a person would hear for its last action.
# * **room** switches to another val/test room of the preset.
#
# **The panels**: the first-person RGB image $\bm I_t$ and its class segmentation $\tilde{\bm I}_t$
# (what the policy's CNN reads, shown enlarged), the caption $\mathcal{U}(\bm I_t)$, the detections
# $\mathcal{O}(\bm I_t)$ with their confidences, and the score the agent is judged by,
#
# $$\mathrm{score}(\bm I) = \mathrm{sim}(\bm I, \mathcal{U}(\bm I)) + \lambda \frac{|\mathcal{O}(\bm I)|}{N},$$
#
# split into its two terms. The mini-map colours every reachable position by its best score over
# the 8 headings; red is your path, the blue arrow your pose, the star the room's best viewpoint
# ($s_{\max}$). Errors raised by a button show up in the box at the bottom.

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"
room_id = None      # which val/test room of the preset to open first (None: the first one)

# %%
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch
from IPython.display import display

from esd_lib.agent.demonstrations import load_demonstrations
from esd_lib.agent.policy import load_policy
from esd_lib.app.instructions import describe_action
from esd_lib.app.widgets import AgentStepper
from esd_lib.config import load_config
from esd_lib.pipeline import best_checkpoint, load_worlds, make_describer, run_folder
from esd_lib.train.il import train_il

config = load_config(preset, overrides)
run_dir = run_folder(run_dir)
torch.set_num_threads(1)  # one policy step at a time: more threads only contend on a shared machine
describer = make_describer(config)
test_rooms = list(config.rooms("valtest"))
room_id = room_id or test_rooms[0]
assert room_id in test_rooms, f"{room_id} is not a val/test room of preset {config.name}: {test_rooms}"
start = time.perf_counter()
worlds = load_worlds(config, "valtest", describer)
print(f"{len(worlds)} val/test rooms of preset {config.name} ({time.perf_counter() - start:.1f} s): "
      + ", ".join(f"{w.room_id} ({w.num_viewpoints} viewpoints, s_max {w.s_max:.3f})" for w in worlds))

# %% [markdown]
# ## The policy
#
# The paper-recipe IL+RL checkpoint of notebook 05 (the run's first seed) when this run has one,
# else its IL (RGB+Segm.) checkpoint. Without any, a tiny imitation-learning policy is
# trained here in a minute (2 epochs on the preset's demonstrations): it will not be good, but the
# buttons work the same.

# %%
def find_checkpoint(run_dir: Path):
    """The paper-recipe IL+RL policy of the run's first seed, else its IL (RGB+Segm.), else None."""
    for method in ("IL+RL (RGB+Segm.)", "IL (RGB+Segm.)"):
        try:
            return best_checkpoint(run_dir, method, config.seeds[0])
        except FileNotFoundError:
            continue
    return None


checkpoint = find_checkpoint(run_dir)
if checkpoint is None:
    tiny_dir = run_dir / "manual_agent" / "tiny_il"  # outside checkpoints/: not mistaken for a method
    train_worlds = load_worlds(config, "train", describer)
    demos = load_demonstrations(train_worlds, config.demos)
    tiny = dataclasses.replace(config.il, epochs=2, hidden=64, batch_trajectories=50, progress=False)
    _, history = train_il(train_worlds, demos, [], np.zeros((0, 2), np.int64), tiny, run_dir=tiny_dir)
    print(f"no checkpoint under {run_dir / 'checkpoints'}: trained a tiny IL policy, loss "
          f"{history['train_loss'][0]:.3f} -> {history['train_loss'][-1]:.3f}")
    checkpoint = tiny_dir / "best.pt"
policy = load_policy(checkpoint, device="cpu")
print(f"policy: {checkpoint.relative_to(run_dir)} ({policy.config.variant}, {policy.config.image_size} px)")

# %% [markdown]
# ## Your turn
#
# Try to find the star before the policy does: which views make the captioner name what the
# detector sees, and which only earn "a white wall"?

# %%
stepper = AgentStepper(worlds, policy=policy, starts="test", seed=0)
stepper.model.pick_room(room_id)
display(stepper)

# %% [markdown]
# ## A check that runs headless
#
# The app's logic lives in `stepper.model`, so the notebook can drive it like the buttons do and
# assert that the view follows (under papermill no browser is there to click). Afterwards the
# app goes back to its start, ready for you.

# %%
m = stepper.model
start_v, start_step, start_image = m.viewpoint, stepper.step_label.value, stepper.rgb.value
move = next(k for k in (1, 2, 8, 3, 7, 4, 6, 5) if m.available_moves()[k])  # forward if possible
m.move(move)
m.rotate(4)  # turn around
assert stepper.step_label.value == "step 2" != start_step, stepper.step_label.value
assert m.viewpoint != start_v and stepper.rgb.value != start_image, "the first-person view did not change"
action = m.policy_step()
assert stepper.instruction.value == "policy: " + describe_action(action) and m.steps == 3
actions = m.policy_episode()
assert m.done and stepper.step_label.value.startswith(f"step {m.steps}")
print(f"after 2 manual steps the policy took {len(actions) + 1} step(s) and ended at score "
      f"{m.world.score[m.viewpoint]:.3f} of s_max {m.world.s_max:.3f}: {m.caption()!r}")
m.reset(start=start_v)
assert stepper.step_label.value == "step 0" and stepper.rgb.value == start_image and not m.done
print("manual agent self-check passed")
