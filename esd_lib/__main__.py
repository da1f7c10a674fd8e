"""Command line of the kit.

    python -m esd_lib reproduce --preset quick [--out DIR] [--only 00 01] [--seeds 0 1] [--set KEY=VALUE ...]
                                [--workers N | --scheduler tcp://HOST:8786]
    python -m esd_lib build-views --preset paper [--set render.size=32] [--dask | --scheduler tcp://HOST:8786]
    python -m esd_lib table runs/paper [--out DIR]

A run with one seed (``--seeds N``) also keeps what that seed made in ``DIR/seeds/N/``; ``table``
pools the seed folders of a run folder into its results table (mean and std over the seeds).

``--set`` changes any setting of the run configuration (:mod:`esd_lib.config`) for the whole
series, e.g. ``--set score.lam=1 --set il.epochs=4``. Before any work the command checks the
settings, the seeds, ``--only``, that the cache and the run folder are writable folders and that
Java runs (or ``--no-meteor``), and the render backend's package. Every error is one line naming
the problem (``--debug``, before or after the command, shows the traceback). SIGTERM stops a run
as Ctrl-C does: worker processes end with it.
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import time

# Only the configuration is imported before the arguments are checked: torch, papermill and the
# library's stages are imported in _run once the settings are known to be good, so a bad argument
# or --help answers at once.
from esd_lib.config import PRESETS, ConfigError, load_config


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m esd_lib", description=_plain(__doc__),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="run the notebook series headless through papermill")
    build = sub.add_parser("build-views", help="render the viewpoint cache of a preset")
    table = sub.add_parser("table", help="pool a run folder's seed folders (DIR/seeds/N/) into its results table")
    table.add_argument("run_dir", help="the run folder whose seeds/ to pool, e.g. runs/paper")
    table.add_argument("--out", default=None, help="where to write results.{json,csv,md} (default: run_dir)")
    table.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    for p in (rep, build):
        p.add_argument("--preset", default="quick", choices=sorted(PRESETS),
                       help="the settings the run starts from, before any --set: quick (the kit's small "
                            "run) or paper (the paper's protocol) (default: %(default)s)")
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show tracebacks (also before the command)")
        p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="change a setting for the whole run, e.g. score.lam=1 (repeatable)")
    rep.add_argument("--out", default=None, help="run folder (default runs/<preset>)")
    rep.add_argument("--only", nargs="+", default=None, help="run only notebooks whose names start so, e.g. 00 01")
    rep.add_argument("--seeds", nargs="+", type=int, default=None, help="training seeds (default: the preset's)")
    rep.add_argument("--no-meteor", action="store_true",
                     help="leave METEOR out of the results table (it needs Java); same as --set meteor=false")
    rep.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                     help="training jobs of notebooks 04-05 on a local dask cluster of N single-threaded worker "
                          "processes (default: one per core; 1: one after the other in the notebook)")
    rep.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                     help="run the training jobs on the workers of a running dask scheduler (they must share the "
                          "cache and run folders)")
    engine = build.add_mutually_exclusive_group()
    engine.add_argument("--dask", action="store_true",
                        help="render on a local dask.distributed cluster (2 worker processes, 1 thread each)")
    engine.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                        help="render on the workers of a running dask scheduler (they must share the cache folder)")
    return parser


def _plain(text: str) -> str:
    """A docstring as a terminal shows it: reST's ``code`` and :role:`target` markup removed."""
    return re.sub(r":[a-z]+:`([^`]*)`", r"\1", text).replace("``", "")


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (``--workers``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def check_workers(workers: int | None, scheduler: str | None) -> int:
    """The worker count (default: the cores); a one-line warning for more workers than cores, a
    RuntimeError for an unreachable scheduler (or a server there that is not dask), a ValueError for
    both ``workers`` and ``scheduler``: all before any work."""
    from esd_lib.core.cluster import dask_client

    cores = os.cpu_count() or 1
    if scheduler is not None and workers is not None:  # the scheduler's own workers run the jobs
        raise ValueError("--workers and --scheduler exclude each other: with --scheduler the jobs run on that "
                         "scheduler's workers (start more with `dask worker ADDRESS --nthreads 1`)")
    if scheduler is not None:
        with dask_client(scheduler, connect_timeout=10.0):
            pass  # reachable, and has workers
        return workers or 1
    workers = cores if workers is None else workers
    if workers > cores:
        print(f"[reproduce] warning: --workers {workers} is more than this machine's {cores} cores; "
              "the jobs will share them", file=sys.stderr)
    return workers


def check_backend(name: str) -> None:
    """ValueError for a backend that is not registered, ImportError (one line, how to install it) for
    one whose simulator package is missing: before any work, not in the first notebook."""
    from esd_lib.sim import get_backend

    backend = get_backend(name)
    check = getattr(backend, "check_available", None)  # backends may offer a cheap check
    if check is not None:
        check()


def _terminate(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _silence_stderr() -> None:
    """Send whatever this process writes to stderr from now on to /dev/null, at the descriptor.

    After an interrupt the one line is all there is to say, but the run's teardown still talks:
    papermill's cell task, interrupted with the kernel, is reported as "Task exception was never
    retrieved" with the notebook's KeyboardInterrupt and dask's warnings when it is collected, as
    late as the interpreter's exit. The kernel and the dask workers still end (no orphans)."""
    sys.stderr.flush()
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stderr.fileno())
    os.close(devnull)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    args.debug = getattr(args, "debug", False)
    previous = signal.signal(signal.SIGTERM, _terminate)  # a plain `kill` shuts down like Ctrl-C
    try:
        return _run(args)
    except KeyboardInterrupt:
        print(f"[{args.command}] interrupted; finished work is kept and the next run resumes", file=sys.stderr)
        if argv is None:  # this process is the command (python -m esd_lib, esd): its teardown stays quiet
            _silence_stderr()
        return 130
    except (ConfigError, ValueError, TypeError, OSError, RuntimeError, ImportError) as err:
        if args.debug:
            raise
        print(f"[{args.command}] error: {err}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)


def _check_no_double_settings(args) -> None:
    """ValueError when an option and a ``--set`` give the same setting (``--seeds 0 --set seeds=1,2``):
    one of them would win silently."""
    keys = {o.split("=", 1)[0].strip() for o in args.overrides}
    for option, key, given in (("--seeds", "seeds", getattr(args, "seeds", None) is not None),
                               ("--no-meteor", "meteor", getattr(args, "no_meteor", False))):
        if given and key in keys:
            raise ValueError(f"{option} and --set {key}=... both set {key}: give one of them")


def _table(args) -> int:
    """``table``: the results table of a run folder's seed folders."""
    from esd_lib.evaluation.seeds import table_from_seeds

    out = args.out or args.run_dir
    _, meta = table_from_seeds(args.run_dir, out)
    print(open(os.path.join(out, "results.md"), encoding="utf-8").read())
    print(f"[table] seeds {meta['seeds']} pooled into {out}/results.{{json,csv,md}}")
    return 0


def _run(args) -> int:
    if args.command == "table":
        return _table(args)
    overrides = list(args.overrides)
    _check_no_double_settings(args)
    if getattr(args, "seeds", None) is not None:
        overrides.append("seeds=" + ",".join(str(s) for s in args.seeds))
    if getattr(args, "no_meteor", False):
        overrides.append("meteor=false")
    config = load_config(args.preset, overrides)  # a bad key or value fails here, before any work
    from esd_lib.core.cache import cache_root, remove_stale_temporaries, writable_folder
    from esd_lib.reproduce import NotebookFailed, reproduce, run_dir_of, select_notebooks

    check_backend(config.render.backend)
    cache = cache_root()  # CacheError when $ESD_CACHE is a file or not writable
    for option in ("out", "scheduler"):
        value = getattr(args, option, None)
        if value is not None and not value.strip():
            raise ValueError(f"--{option} is empty; give a {'folder' if option == 'out' else 'scheduler address'} "
                             "or leave the option out")
    if args.command == "reproduce":
        select_notebooks(args.only)  # ValueError naming what matched nothing
        out_dir = writable_folder(run_dir_of(config, args.out), "the run folder (--out)")
        if config.meteor:
            from esd_lib.evaluation.java import require_java

            require_java("METEOR in the results table (or run with --no-meteor)")
        workers = check_workers(args.workers, args.scheduler)
        removed = remove_stale_temporaries(cache, out_dir)
        if removed:
            print(f"[reproduce] removed {removed} temporary files a killed run left behind")
        try:
            out = reproduce(args.preset, out_dir, args.only, overrides, workers=workers, scheduler=args.scheduler)
        except NotebookFailed as err:
            print(f"[reproduce] FAILED: {err}", file=sys.stderr)
            return 1
        print(f"[reproduce] all notebooks ran; outputs in {out}")
        return 0
    if args.command == "build-views":
        from esd_lib.core.cluster import dask_executor
        from esd_lib.renders.views import build_views

        remove_stale_temporaries(cache / "views")
        start = time.perf_counter()
        if args.dask or args.scheduler:
            with dask_executor(args.scheduler) as executor:
                files = build_views(config.all_rooms(), config.render, executor=executor)
        else:
            files = build_views(config.all_rooms(), config.render)
        size = sum(views.path.stat().st_size for views in files.values())
        print(f"[build-views] {len(files)} rooms cached in {time.perf_counter() - start:.1f} s, "
              f"{size / 2**20:.1f} MiB")
        return 0
    return 2


if __name__ == "__main__":
    sys.exit(main())
