"""Whether a learned row's checkpoints are the finished run its configuration asks for.

A table must only report a model trained with the run's own settings, to the end. Every
checkpoint records its run key (the trainer's settings, the network, the inputs) and how many
rounds it holds (:mod:`esd_lib.core.fitting`), so before a row is evaluated::

    check_trained(folder, "IL (RGB)", seed, config)   # TrainedMismatch naming what differs

refuses a folder trained with other settings (``--set il.lr=0.5`` on a run made with the
defaults), for another number of rounds (``il.epochs=3`` on a 12-epoch run), from another IL
checkpoint, or not finished (a run killed at epoch 11 of 12). Resuming or retraining is the
training notebook's job (it does both when run again with the same settings).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from esd_lib.agent.policy import built_config
from esd_lib.config import RunConfig
from esd_lib.core.cache import file_sha256
from esd_lib.core.checkpoints import CheckpointError, load_checkpoint
from esd_lib.evaluation.methods import REGISTRY
from esd_lib.train.lookahead import network_config
from esd_lib.train.rl import literature_recipe

#: The fine-tuned row that uses the literature's REINFORCE recipe instead of the run's ``rl`` settings.
LITERATURE_ROW = "IL+RL (RGB+Segm.), entropy + Adam"
#: What a round is called in a checkpoint's metadata, by the settings field that counts them.
ROUND_KEYS = {"epochs": "epoch", "updates": "update"}


class TrainedMismatch(CheckpointError):
    """A method's checkpoints were made with other settings than the run's, or training did not finish."""


def trainer_settings(config: RunConfig, method: str, seed: int):
    """The trainer settings (ILConfig, RLConfig or LookaheadConfig) of ``method``'s run for ``seed``."""
    training = REGISTRY[method].training
    if training == "il":
        settings = config.il
    elif training == "lookahead":
        settings = config.lookahead
    else:
        settings = literature_recipe(config.rl) if method == LITERATURE_ROW else config.rl
    return dataclasses.replace(settings, seed=seed)


def expected_policy(config: RunConfig, method: str) -> dict:
    """The network settings ``method`` trains, as its checkpoints record them."""
    m = REGISTRY[method]
    if m.training == "lookahead":
        policy = network_config(config.lookahead, config.policy)
    else:
        policy = dataclasses.replace(config.policy, variant=m.variant)
    return built_config(policy).to_dict()


def trainer_notebook(method: str) -> str:
    """The notebook that trains ``method``: 04 (IL, look-ahead) or 05 (REINFORCE)."""
    return "04" if REGISTRY[method].training in ("il", "lookahead") else "05"


def check_trained(folder: Path | str, method: str, seed: int, config: RunConfig, init: Path | None = None) -> None:
    """TrainedMismatch unless ``folder`` (a method's checkpoint folder) holds a finished run made
    with ``config``'s settings: its best.pt (when present) and last.pt carry the run key of those
    settings, and last.pt has all of the rounds asked. ``init``: the IL checkpoint a fine-tuned
    method must have started from."""
    folder = Path(folder)
    settings = trainer_settings(config, method, seed)
    last = folder / "last.pt"
    if not last.is_file():
        raise TrainedMismatch(f"{last} is missing, so whether {method!r} seed {seed} finished training cannot be "
                              f"told: rerun notebook {trainer_notebook(method)} to retrain it")
    field, notebook = settings.LENGTH, trainer_notebook(method)
    asked, done = getattr(settings, field), load_checkpoint(last)[1].get(ROUND_KEYS[field])
    differing = []
    for path in (folder / "best.pt", last):  # best.pt is what is evaluated, last.pt how far the run got
        if path.is_file():
            differing += _differences(load_checkpoint(path)[1], settings, expected_policy(config, method), init)
    if isinstance(done, int) and done > asked:  # a longer run is another run, not a finished one
        differing.append(f"{settings.PREFIX}.{field} (checkpoint {done}, run {asked})")
    if differing:  # the trainers start a run of other settings, or a longer one, over
        raise TrainedMismatch(f"{folder} was trained with other settings than this run's: "
                              f"{'; '.join(dict.fromkeys(differing))}; rerun notebook {notebook} with these "
                              "settings to retrain, or evaluate with the settings it was trained with")
    if done != asked:
        raise TrainedMismatch(f"{last} holds {done} of the {asked} {field} of {method!r} seed {seed}: its training "
                              f"did not finish; rerun notebook {notebook} to resume it")


def _differences(meta: dict, settings, policy: dict, init: Path | None) -> list[str]:
    """"key (checkpoint X, run Y)" for each setting the checkpoint's run key has otherwise."""
    key = meta.get("run_key") if isinstance(meta.get("run_key"), dict) else {}
    wanted = {f"{settings.PREFIX}.{k}": v for k, v in _plain(settings.run_key()).items()}
    wanted.update({f"policy.{k}": v for k, v in _plain(policy).items()})
    found = {f"{settings.PREFIX}.{k}": v for k, v in (key.get("config") or {}).items()}
    found.update({f"policy.{k}": v for k, v in (key.get("policy") or {}).items()})
    out = [f"{k} (checkpoint {found.get(k)!r}, run {v!r})" for k, v in wanted.items() if found.get(k) != v]
    if init is not None and key.get("init") != file_sha256(init)[:16]:
        out.append(f"its IL start ({init} was retrained after it)")  # RL's key holds its start's sha256
    return out


def _plain(d: dict) -> dict:
    """``d`` as JSON reads it back (tuples as lists), to compare with a checkpoint's metadata."""
    return json.loads(json.dumps(d))
