"""``bench``: the command line. A thin layer: every command calls a plain Python function.

Errors a user can fix (bad flags, bad files) print one line and exit with code 2.
"""
from __future__ import annotations

import argparse
import os
import sys

from simulation.errors import WalkbenchError


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def _default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def _add_data(sub) -> None:
    data = sub.add_parser("data", help="generate and inspect the shared dataset")
    data_sub = data.add_subparsers(dest="data_command", required=True, parser_class=_Parser)
    gen = data_sub.add_parser("generate", help="simulate walks and write a dataset folder")
    gen.add_argument("--profile", default="paper", help="dataset size: quick or paper (default: paper)")
    gen.add_argument("--episodes", type=int, help="total number of walks (split 80/10/10)")
    gen.add_argument("--seconds", type=float, help="simulated seconds a walk")
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--slope-max", type=float, help="largest slope magnitude m1 in degrees (default 5)")
    gen.add_argument("--stiffness", type=float, nargs=2, metavar=("LO", "HI"),
                     help="stiffness range kp in N/m (default 1000 3000)")
    gen.add_argument("--jobs", type=int, default=None, help="parallel walks (default: all cores)")
    gen.add_argument("--backend", default="loky", help="loky (default) or dask")
    gen.add_argument("--address", help="dask scheduler address (default: a LocalCluster)")
    gen.add_argument("--out", help="folder to write (default: the cache, keyed by the config)")
    gen.set_defaults(func=_data_generate)
    show = data_sub.add_parser("show", help="draw features, labels and the walker (PNGs and a GIF)")
    show.add_argument("dir", help="a dataset folder")
    show.add_argument("--out", help="where to write the figures (default: DIR/figures)")
    show.add_argument("--split", default="test")
    show.add_argument("--gif-seconds", type=float, default=6.0)
    show.set_defaults(func=_data_show)


def _add_cache(sub) -> None:
    c = sub.add_parser("cache", help="list or clear generated data")
    c_sub = c.add_subparsers(dest="cache_command", required=True, parser_class=_Parser)
    c_sub.add_parser("list", help="list cached folders").set_defaults(func=_cache_list)
    clear = c_sub.add_parser("clear", help="remove cached folders")
    clear.add_argument("--kind", help="only this kind (for example: datasets)")
    clear.set_defaults(func=_cache_clear)


def _data_generate(args) -> int:
    import time

    from simulation.dataset import generate, make_config

    config = make_config(args.profile, episodes=args.episodes, seconds=args.seconds, seed=args.seed,
                         slope_max=args.slope_max, stiffness=args.stiffness)
    jobs = args.jobs if args.jobs is not None else _default_jobs()
    start = time.perf_counter()
    folder = generate(config, args.out, jobs=jobs, backend=args.backend, address=args.address,
                      progress=sys.stderr.isatty())
    from simulation.dataset import load_manifest

    manifest = load_manifest(folder)
    splits = ", ".join(f"{s} {v['samples']} samples / {len(v['episodes'])} walks" for s, v in manifest["splits"].items())
    print(f"dataset {folder}")
    print(f"  {splits}; falls {manifest['falls']['count']}; hash {manifest['hash'][:16]}; "
          f"{time.perf_counter() - start:.1f} s")
    return 0


def _data_show(args) -> int:
    from simulation.show import show

    for path in show(args.dir, args.out, split=args.split, gif_seconds=args.gif_seconds):
        print(path)
    return 0


def _cache_list(args) -> int:
    from simulation import cache

    rows = cache.entries()
    print(f"cache: {cache.cache_root()}")
    if not rows:
        print("  (empty)")
    for row in rows:
        print(f"  {row['kind']:<10} {row['key']:<18} {row['bytes'] / 1e6:9.1f} MB  {row['path']}")
    return 0


def _cache_clear(args) -> int:
    from simulation import cache

    removed = cache.clear(args.kind)
    print(f"removed {removed} cached folder(s) from {cache.cache_root()}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_data(sub)
    _add_cache(sub)
    return parser


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a bad flag (2, one line already printed)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return args.func(args)
    except WalkbenchError as exc:
        print(f"bench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("bench: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
