"""Command line: ``python -m esd_lib reproduce --preset quick|paper [--out DIR]``."""
from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m esd_lib", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="run the notebook series headless through papermill")
    rep.add_argument("--preset", default="quick", choices=["quick", "paper"])
    rep.add_argument("--out", default=None, help="run folder (default runs/<preset>)")
    rep.add_argument("--only", nargs="*", default=None, help="run only notebooks whose names start so, e.g. 00 01")
    rep.add_argument("--seeds", nargs="*", type=int, default=None, help="training seeds (default: the preset's)")
    build = sub.add_parser("build-views", help="render the viewpoint cache of a preset")
    build.add_argument("--preset", default="quick", choices=["quick", "paper"])
    args = parser.parse_args(argv)

    if args.command == "reproduce":
        from esd_lib.reproduce import NotebookFailed, reproduce

        try:
            out = reproduce(args.preset, args.out, args.only, args.seeds)
        except NotebookFailed as err:
            print(f"[reproduce] FAILED: {err}", file=sys.stderr)
            return 1
        print(f"[reproduce] all notebooks ran; outputs in {out}")
        return 0
    if args.command == "build-views":
        import time

        from esd_lib.renders.views import RenderSpec, build_views
        from esd_lib.config import get_preset

        preset = get_preset(args.preset)
        start = time.perf_counter()
        paths = build_views(preset.all_rooms(), RenderSpec(size=preset.render_size))
        size = sum(p.stat().st_size for p in paths.values())
        print(f"[build-views] {len(paths)} rooms cached in {time.perf_counter() - start:.1f} s, "
              f"{size / 2**20:.1f} MiB")
        return 0
    return 2


if __name__ == "__main__":
    sys.exit(main())
