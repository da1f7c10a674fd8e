"""What the notebook series shares: a run's worlds, its describer, its folders and checkpoints.

Every notebook starts from the same three parameters (``preset``, ``overrides``, ``run_dir``)::

    config = load_config(preset, overrides)          # esd_lib.config
    run_dir = run_folder(run_dir)                    # absolute, against the repository root
    train_worlds = load_worlds(config, "train")      # renders, scores, worlds (cached)

and finds each learned method's checkpoints with :func:`checkpoint_dir` / :func:`best_checkpoint`,
its trained policy with :func:`load_method_policy`.
"""
from __future__ import annotations

import dataclasses
import json
import math
import resource
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm.auto import tqdm

from esd_lib.agent.demonstrations import load_demonstrations
from esd_lib.agent.env import ESDEnv
from esd_lib.agent.env import check_arguments as check_env_arguments
from esd_lib.agent.episodes import all_starts
from esd_lib.agent.lookahead import LookaheadPolicy
from esd_lib.agent.policy import load_policy
from esd_lib.agent.world import RoomWorld, world_from_views
from esd_lib.config import SEGMENTATIONS, RLConfig, RunConfig, load_config
from esd_lib.core.cache import REPO
from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.core.cluster import dask_client, require_distributed
from esd_lib.core.timings import record_training_jobs
from esd_lib.describers.registry import describer_by_name
from esd_lib.evaluation.methods import IL_ROWS, LEARNED_METHODS, LOOKAHEAD_ROWS, REGISTRY
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.evaluation.trained import check_trained
from esd_lib.perception.segmentation import ensure_predicted_classes, predictions_path, segmenter_sha256
from esd_lib.renders.views import build_views
from esd_lib.train.il import train_il
from esd_lib.train.lookahead import load_lookahead, train_lookahead
from esd_lib.train.rl import literature_recipe, train_rl

#: checkpoint folder of each learned method under ``run_dir/checkpoints/`` (from the methods' registry)
METHOD_DIRS = {name: REGISTRY[name].folder for name in LEARNED_METHODS}
#: The imitation-learning rows: (policy input, where its Segm. channels come from).
IL_METHODS = {name: (REGISTRY[name].variant, REGISTRY[name].segmentation or "learned") for name in IL_ROWS}
#: The IL row whose best.pt the IL+RL rows fine-tune.
RL_INIT = "IL (RGB+Segm.)"


def segmentation_of(method: str, config: RunConfig) -> str:
    """The Segm. input a method's policy reads: "oracle" for the oracle-segmentation row, else the run's."""
    m = REGISTRY.get(method)
    return m.segmentation if m is not None and m.segmentation else config.segmentation


def run_folder(run_dir: Path | str) -> Path:
    """``run_dir`` as an absolute path (relative ones are taken from the repository root, so
    papermill, JupyterLab and the command line agree), created if missing."""
    path = Path(run_dir).expanduser()
    path = path if path.is_absolute() else REPO / path
    path.mkdir(parents=True, exist_ok=True)
    return path


def make_describer(config: RunConfig):
    """The describer U(I) the configuration names (``config.describer``: "captioner", "dense" or
    "paragraph"), from the shipped weights, with the configuration's ``describe`` settings."""
    return describer_by_name(config.describer, settings=config.describe)


def load_worlds(config: RunConfig, split: str, describer=None, segmentation: str | None = None) -> list[RoomWorld]:
    """The run's ``split`` rooms ("train" or "valtest") as scored RoomWorlds (caches built as needed).

    ``segmentation`` overrides ``config.segmentation`` ("learned" or "oracle").
    """
    describer = make_describer(config) if describer is None else describer
    files = build_views(config.rooms(split), config.render)  # renders the missing rooms in parallel
    seg = config.segmentation if segmentation is None else segmentation
    return [world_from_views(views, describer, config.detector, config.score_reading, seg) for views in files.values()]


def predict_segmentations(config: RunConfig, split: str, workers: int = 1, scheduler: str | None = None) -> int:
    """Run the learned segmenter over every viewpoint of the ``split`` rooms not predicted yet, and
    cache the class maps (:func:`esd_lib.perception.segmentation.load_predicted_classes`); returns how
    many rooms it predicted.

    The paper preset's 100 train rooms take about 14 s each on one core, so with ``workers > 1``
    (or a ``scheduler``) the rooms are tasks of a dask cluster, as the training jobs are. A room's
    predictions do not depend on who computes them: every worker runs the segmenter on one thread.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    files = build_views(config.rooms(split), config.render)
    sha = segmenter_sha256()
    todo = [views for views in files.values() if not predictions_path(views, sha).exists()]
    if not todo:
        return 0
    if workers == 1 and scheduler is None:
        for views in tqdm(todo, desc=f"segmenter on the {split} rooms", unit="room"):
            ensure_predicted_classes(views)
        return len(todo)
    distributed = require_distributed()
    with dask_client(scheduler, workers) as client:
        futures = client.map(ensure_predicted_classes, todo, pure=False)
        for future in tqdm(distributed.as_completed(futures), total=len(todo),
                           desc=f"segmenter on the {split} rooms ({workers} workers)", unit="room"):
            future.result()
    return len(todo)


def load_worlds_by_segmentation(config: RunConfig, split: str, segmentations) -> dict[str, list[RoomWorld]]:
    """``{segmentation: worlds}`` of the ``split`` rooms for each of ``segmentations`` ("learned",
    "oracle"), for the notebooks that compare the learned segmenter's input with the exact one.

    The rooms are loaded once: an "oracle" list shares every table (scores, transitions, bag of
    words, renders) with the other list and differs only in the policy's Segm. input, so the paper
    preset's 100 train rooms are not held twice.
    """
    wanted = list(dict.fromkeys(segmentations))
    if not wanted or not set(wanted) <= set(SEGMENTATIONS):
        raise ValueError(f"segmentations must be a non-empty list of {SEGMENTATIONS}, got {list(segmentations)!r}")
    first = "learned" if "learned" in wanted else wanted[0]
    worlds = {first: load_worlds(config, split, segmentation=first)}
    for seg in wanted:
        if seg not in worlds:  # only "oracle" can follow "learned"
            worlds[seg] = with_oracle_segmentation(worlds[first])
    return worlds


def with_oracle_segmentation(worlds: list[RoomWorld]) -> list[RoomWorld]:
    """The same worlds with the renderer's exact class map as the policy's Segm. input (tables shared)."""
    return [dataclasses.replace(w, segmentation=w.class_ids, segmentation_source="oracle") for w in worlds]


def checkpoint_dir(run_dir: Path | str, method: str, seed: int) -> Path:
    """``run_dir/checkpoints/<method folder>/seed<k>``; ValueError for an unknown method."""
    if method not in METHOD_DIRS:
        raise ValueError(f"unknown method {method!r}; expected one of {list(METHOD_DIRS)}")
    return Path(run_dir) / "checkpoints" / METHOD_DIRS[method] / f"seed{seed}"


def best_checkpoint(run_dir: Path | str, method: str, seed: int, config: RunConfig | None = None) -> Path:
    """The best.pt of a trained method, or its last.pt when the run never validated (its last.pt records
    no best score); FileNotFoundError naming the file otherwise, never a silent fall-back to last.pt.

    With ``config`` the run must also be finished and made with its settings
    (:func:`esd_lib.evaluation.trained.check_trained`; a TrainedMismatch names what differs)."""
    folder = checkpoint_dir(run_dir, method, seed)
    best, last = folder / "best.pt", folder / "last.pt"
    if config is not None and (best.exists() or last.exists()):
        init = best_checkpoint(run_dir, RL_INIT, seed, config) if REGISTRY[method].training == "il+rl" else None
        check_trained(folder, method, seed, config, init)
    if best.exists():
        return best
    if last.exists():
        score = load_checkpoint(last)[1].get("best")
        if not (isinstance(score, (int, float)) and math.isfinite(score)):  # never validated: last.pt is the result
            return last
        raise FileNotFoundError(f"{best} is missing, but {last} records a best validation score of {score:.4g}: "
                                f"rerun the notebook that trains {method!r} (04 for IL and look-ahead, 05 for RL) "
                                "to retrain it rather than evaluate the last epoch")
    raise FileNotFoundError(f"no checkpoint of {method!r} seed {seed} in {folder}: run the notebook that trains it "
                            "(04 for IL and look-ahead, 05 for RL) with the same run_dir")


def load_method_policy(run_dir: Path | str, method: str, seed: int, config: RunConfig):
    """The trained policy of a learned method from its best checkpoint, ready for
    :func:`~esd_lib.agent.episodes.run_episodes`: a NavPolicy, or for the kit recipe a
    LookaheadPolicy acting with the run's ``lookahead.margin``."""
    path = best_checkpoint(run_dir, method, seed, config)  # refused unless finished with config's settings
    if REGISTRY[method].training == "lookahead":
        return LookaheadPolicy(load_lookahead(path), config.lookahead.margin, name=method)
    return load_policy(path)


def make_env(preset: str | RunConfig | None = None, split: str = "train", overrides=(),
             worlds: list[RoomWorld] | None = None, **kwargs) -> ESDEnv:
    """ESD-v0's entry point: ``gymnasium.make("ESD-v0", preset="quick", split="train")``.

    With ``preset`` (a preset name or a RunConfig, plus dotted ``overrides`` as in
    :func:`esd_lib.config.load_config`) it builds the run's worlds itself with :func:`load_worlds`
    (caches built as needed): ``split="train"`` gives the train rooms and their train starts,
    "val" / "test" the val/test rooms and their validation / test starts. With ``worlds`` it
    uses those RoomWorlds as they are (starts from ``starts=``, default every viewpoint; ``split``
    is not used). Other keyword arguments (``max_steps``, ``rho``, ``invalid_action``,
    ``render_mode``, or ``starts`` to replace the split's) go to :class:`ESDEnv`. ValueError for
    an unknown preset or split, a bad override, or both or neither of ``preset`` and ``worlds``.
    """
    unknown = sorted(set(kwargs) - {"starts", "max_steps", "rho", "invalid_action", "render_mode"})
    if unknown:
        raise TypeError(f"ESD-v0 got unknown argument(s) {unknown}; it takes preset, split, overrides, worlds, "
                        "starts, max_steps, rho, invalid_action and render_mode")
    check_env_arguments(**kwargs)  # before any world is built (minutes for a preset)
    if worlds is not None:
        if preset is not None or overrides:
            raise ValueError("ESD-v0 takes either worlds= or preset= (with overrides=), not both")
        if split != "train":
            raise ValueError(f"split={split!r} picks a preset's rooms; with worlds= choose the starts with starts=")
        return ESDEnv(worlds, **kwargs)
    if preset is None:
        raise ValueError('ESD-v0 needs preset= (e.g. gymnasium.make("ESD-v0", preset="quick", split="train")) '
                         "or worlds=[RoomWorld, ...]")
    splits = {"train": ("train", "train"), "val": ("valtest", "val"), "test": ("valtest", "test")}  # rooms, starts
    if split not in splits:
        raise ValueError(f"split must be one of {list(splits)}, got {split!r}")
    rooms, starts = splits[split]
    config = load_config(preset, overrides)  # ConfigError (a ValueError) for an unknown preset or override
    kwargs.setdefault("starts", starts)
    return ESDEnv(load_worlds(config, rooms), **kwargs)


make_env.metadata = ESDEnv.metadata  # gymnasium.make reads the entry point's render modes (wrappers for "human")


def rl_selection(run_dir: Path | str, method: str, seed: int) -> dict:
    """Which update a fine-tuned method's best.pt holds, chosen on the selection starts among updates
    >= 1, with its selection SoL / s_max and that of update 0 (the initial policy, reported apart)."""
    _, meta = load_checkpoint(best_checkpoint(run_dir, method, seed))
    history = meta["history"]
    curve = dict(zip(history["val_update"], history["val_SoL/s_max"]))
    return {"method": method, "seed": seed, "chosen_update": int(meta["update"]),
            "selection_SoL/s_max": float(curve[meta["update"]]),
            "update_0_selection_SoL/s_max": float(curve[0]) if 0 in curve else None}


# ----------------------------------------------------------------------------- training jobs
@dataclass(frozen=True)
class TrainingJob:
    """One training run of a notebook, independent of the others: an IL variant or the kit recipe's
    look-ahead regression (notebook 04), or a REINFORCE run (notebook 05) of one method and seed. A
    job rebuilds its worlds from the caches, so it runs the same in the notebook's kernel or in a
    dask worker process."""

    method: str
    """The method (a learned row of :data:`esd_lib.evaluation.methods.REGISTRY`)."""
    seed: int
    config: RunConfig
    run_dir: str
    """The run folder; the checkpoints go to :func:`checkpoint_dir` of it."""
    rl: RLConfig | None = None
    """REINFORCE settings of an RL job (its seed is the job's)."""
    init: str | None = None
    """The IL checkpoint an IL+RL job starts from."""

    @property
    def folder(self) -> Path:
        return checkpoint_dir(self.run_dir, self.method, self.seed)


def il_jobs(config: RunConfig, run_dir: Path | str) -> list[TrainingJob]:
    """Notebook 04's jobs: every IL row, then the kit recipe's look-ahead, for every seed of the run."""
    return [TrainingJob(m, s, config, str(run_dir)) for m in (*IL_METHODS, *LOOKAHEAD_ROWS) for s in config.seeds]


def rl_jobs(config: RunConfig, run_dir: Path | str) -> list[TrainingJob]:
    """Notebook 05's jobs for every seed: IL+RL and RL from scratch with the run's REINFORCE settings,
    and IL+RL with the literature's recipe (an extra row); the IL+RL ones start from IL (RGB+Segm.)."""
    jobs = []
    for s in config.seeds:
        il = str(best_checkpoint(run_dir, RL_INIT, s, config))  # never fine-tune an unfinished or other IL run
        jobs += [TrainingJob("IL+RL (RGB+Segm.)", s, config, str(run_dir), config.rl, il),
                 TrainingJob("RL (RGB+Segm.)", s, config, str(run_dir), config.rl),
                 TrainingJob("IL+RL (RGB+Segm.), entropy + Adam", s, config, str(run_dir),
                             literature_recipe(config.rl), il)]
    return jobs


#: This process's train worlds: {run configuration: {segmentation: worlds}}, one configuration at a time.
_PROCESS_WORLDS: dict[str, dict[str, list[RoomWorld]]] = {}


def process_train_worlds(job: TrainingJob) -> list[RoomWorld]:
    """The job's train worlds, loaded once per process: a dask worker that runs several jobs of a run
    loads the rooms (and fills their lazily computed tables) for the first only, as the notebook's
    own loop does, so a job costs the same on a worker as in the kernel."""
    key, seg = json.dumps(job.config.to_dict(), sort_keys=True), segmentation_of(job.method, job.config)
    if key not in _PROCESS_WORLDS:
        _PROCESS_WORLDS.clear()  # a new run: never hold two runs' worlds
        _PROCESS_WORLDS[key] = {}
    worlds = _PROCESS_WORLDS[key]
    if seg not in worlds:
        if seg == "oracle" and "learned" in worlds:  # shares every table, as load_worlds_by_segmentation
            worlds[seg] = with_oracle_segmentation(worlds["learned"])
        else:
            worlds[seg] = load_worlds(job.config, "train", segmentation=seg)
    return worlds[seg]


#: Seconds per unit of work on one thread (the quick preset's jobs in the notebooks' own loop on a
#: 2-core machine, ``runs/quick/training_jobs.json``): an IL demonstration-epoch, a look-ahead
#: viewpoint-epoch, a REINFORCE episode-update. Only their ratios matter: they order the jobs.
SECONDS_PER_UNIT = {"il": 0.005, "lookahead": 0.0005, "rl": 0.033}
#: How much longer an episode-update of REINFORCE from scratch takes than one from an IL policy.
FROM_SCRATCH = 4.0


def expected_seconds(job: TrainingJob) -> float:
    """A rough training time of ``job`` on one thread (seconds), from its length and data:
    :func:`run_training_jobs` starts the longest first, so no worker idles at the end."""
    kind, c = REGISTRY[job.method].training, job.config
    if kind == "il":
        units = c.il.epochs * c.demos.per_room * len(c.rooms("train"))
    elif kind == "lookahead":
        units = c.lookahead.epochs * (c.lookahead.views_per_epoch or 0)
    else:  # REINFORCE, from IL ("il+rl") or from scratch
        rl, kind = job.rl or c.rl, "rl"
        units = rl.updates * rl.episodes_per_update * (1 if job.init else FROM_SCRATCH)
    return units * SECONDS_PER_UNIT[kind]


def checkpoint_stamp(folder) -> tuple[int, int] | None:
    """(modification time in ns, size) of a job folder's ``last.pt``; None when it has none. The same
    stamp before and after a job means the job trained nothing: it was finished already."""
    try:
        st = (Path(folder) / "last.pt").stat()
    except FileNotFoundError:
        return None
    return st.st_mtime_ns, st.st_size


def job_time(out: dict) -> str:
    """A training job's time as a notebook says it: "reused" when it was finished already, else its seconds."""
    return "reused" if out.get("reused") else f"{out['seconds']:.0f} s"


def peak_rss_mib() -> float:
    """The peak resident memory of this process so far, MiB (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_training_job(job: TrainingJob, worlds: list[RoomWorld] | None = None, progress: bool = True) -> dict:
    """Train one job (or resume it, or load it when finished): ``{"method", "seed", "history",
    "seconds", "cpu_seconds", "peak_rss_mib", "reused"}`` (wall and this process's CPU seconds: on a
    busy machine the CPU time is what the job itself cost; the peak memory of the process that ran
    it), ``reused`` True when it was finished already (nothing trained or written). ``worlds``: the
    job's train worlds when the caller has them (else this process's,
    :func:`process_train_worlds`, with the Segm. input the method reads)."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    before = checkpoint_stamp(job.folder)
    m = REGISTRY[job.method]
    if worlds is None:
        worlds = process_train_worlds(job)
    select = evaluation_starts(worlds, "select")
    policy = job.config.policy if m.variant is None else dataclasses.replace(job.config.policy, variant=m.variant)
    if m.training == "il":
        demos = load_demonstrations(worlds, job.config.demos)
        il = dataclasses.replace(job.config.il, seed=job.seed, progress=progress)
        _, history = train_il(worlds, demos, worlds, select, il, run_dir=job.folder, policy=policy)
    elif m.training == "lookahead":
        lookahead = dataclasses.replace(job.config.lookahead, seed=job.seed, progress=progress)
        _, history = train_lookahead(worlds, worlds, select, lookahead, run_dir=job.folder, policy=policy)
    else:
        rl = dataclasses.replace(job.rl or job.config.rl, seed=job.seed, progress=progress)
        _, history = train_rl(worlds, all_starts(worlds, "train"), worlds, select, rl, run_dir=job.folder,
                              init=job.init, policy=policy)
    return {"method": job.method, "seed": job.seed, "history": history, "seconds": time.perf_counter() - t0,
            "cpu_seconds": time.process_time() - cpu0, "peak_rss_mib": peak_rss_mib(),
            "reused": before is not None and checkpoint_stamp(job.folder) == before}


def run_training_jobs(jobs: list[TrainingJob], workers: int = 1, scheduler: str | None = None,
                      worlds_of=None) -> list[dict]:
    """Run independent training jobs; results in the jobs' order.

    ``workers=1`` without a ``scheduler`` runs them here one after the other, each with its
    progress bar (``worlds_of(job)`` may hand a job worlds the caller already holds). Otherwise they
    are tasks of a dask.distributed cluster: a local one of ``workers`` single-threaded worker
    processes, or the running scheduler at ``scheduler`` (its workers must see the same cache and
    run folders). Each job trains on one torch thread with its own seed, so its weights are those
    of the serial order; one line is printed per finished job.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers == 1 and scheduler is None:
        results = []
        for j in jobs:
            results.append(run_training_job(j, worlds_of(j) if worlds_of else None))
            record_training_jobs(j.run_dir, results[-1:], "kernel")
        return results
    distributed = require_distributed()
    with dask_client(scheduler, workers) as client:
        # the scheduler hands queued tasks out by priority: the longest job starts first
        futures = [client.submit(run_training_job, j, progress=False, pure=False, priority=expected_seconds(j))
                   for j in jobs]
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[dict | None] = [None] * len(jobs)
        for future in distributed.as_completed(futures):
            out = future.result()
            results[index[future.key]] = out
            record_training_jobs(jobs[index[future.key]].run_dir, [out], "worker")
            print(f"[jobs] {out['method']} seed {out['seed']} done in {out['seconds']:.0f} s "
                  f"({sum(r is not None for r in results)}/{len(jobs)})", flush=True)
    return results
