"""``bench``: the command line. A thin layer: every command calls a plain Python function.

Errors a user can fix (bad flags, bad files) print one line and exit with code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from walkbench.simulation.errors import ConfigError, WalkbenchError
from walkbench.simulation.vocabulary import cpu_count

#: The kinds of folder walkbench keeps in its cache (``bench cache clear --kind``).
CACHE_KINDS = ("datasets", "runs", "suites")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_data(sub) -> None:
    data = sub.add_parser("data", help="generate and inspect the shared dataset")
    data_sub = data.add_subparsers(dest="data_command", required=True, parser_class=_Parser)
    gen = data_sub.add_parser("generate", help="simulate walks and write a dataset folder")
    gen.add_argument("--profile", default="paper", help="dataset size: quick or paper (default: paper)")
    gen.add_argument("--episodes", type=int, help="total number of walks (split 80/10/10)")
    gen.add_argument("--seconds", type=float, help="simulated seconds a walk")
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--slope-max", type=float, help="largest slope magnitude m1 in degrees (default 5)")
    gen.add_argument(
        "--stiffness", type=float, nargs=2, metavar=("LO", "HI"), help="stiffness range kp in N/m (default 1000 3000)"
    )
    gen.add_argument(
        "--controller",
        default="blind",
        help="the gait: blind (default), oracle (adapted to the true terrain), estimated (to --run's estimate)",
    )
    gen.add_argument("--run", help="with --controller estimated: the run whose model's estimate the gait follows")
    gen.add_argument("--mode", help="the run's streaming mode (default: stateful where it has one, else exact)")
    gen.add_argument("--jobs", type=int, default=None, help="parallel walks (default: all cores)")
    gen.add_argument("--backend", default="loky", help="loky (default) or dask")
    gen.add_argument("--address", help="dask scheduler address (default: a LocalCluster)")
    gen.add_argument("--out", help="folder to write (default: the cache, keyed by the config)")
    gen.set_defaults(func=_data_generate)
    join = data_sub.add_parser(
        "aggregate", help="a dataset whose train split adds every walk of another (a DAgger round's data)"
    )
    join.add_argument("base", help="the dataset whose splits are kept (its val and test unchanged)")
    join.add_argument("added", help="the dataset whose walks join the base's train split (walked on another seed)")
    join.add_argument("--out", help="folder to write (default: the cache, keyed by the two datasets)")
    join.set_defaults(func=_data_aggregate)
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

    from walkbench.simulation.dataset import generate, make_config, validate_parallel
    from walkbench.simulation.progress import say

    config = make_config(
        args.profile,
        episodes=args.episodes,
        seconds=args.seconds,
        seed=args.seed,
        slope_max=args.slope_max,
        stiffness=args.stiffness,
        controller=args.controller,
    )
    if args.controller != "estimated" and (args.run is not None or args.mode is not None):
        raise ConfigError(f"--run and --mode go with --controller estimated, not {args.controller}")
    if args.mode is not None and args.run is None:
        raise ConfigError("--mode is the streaming mode of --run's model: give --run RUN")
    jobs = args.jobs if args.jobs is not None else cpu_count()
    validate_parallel(jobs, args.backend, args.address)  # before a model is loaded
    gait = None
    if args.run is not None:
        from walkbench.harness.model_gait import ModelGait

        gait = ModelGait.of_run(args.run, config.sim, args.mode)
    start = time.perf_counter()
    folder = generate(
        config, args.out, jobs=jobs, backend=args.backend, address=args.address, progress=True, log=say, gait=gait
    )
    from walkbench.simulation.dataset import load_manifest

    manifest = load_manifest(folder)
    print(f"dataset {folder}")
    print(
        f"  {_splits_line(manifest)}; falls {manifest['falls']['count']}; hash {manifest['hash'][:16]}; "
        f"{time.perf_counter() - start:.1f} s"
    )
    return 0


def _splits_line(manifest: dict) -> str:
    """A dataset's splits in one line: samples and walks of each."""
    return ", ".join(f"{s} {v['samples']} samples / {len(v['episodes'])} walks" for s, v in manifest["splits"].items())


def _data_aggregate(args) -> int:
    from walkbench.simulation.aggregate import aggregate
    from walkbench.simulation.dataset import load_manifest

    folder = aggregate(args.base, args.added, args.out)
    print(f"dataset {folder}")
    print(f"  {_splits_line(load_manifest(folder))}")
    return 0


def _data_show(args) -> int:
    from walkbench.simulation.progress import say
    from walkbench.simulation.show import show

    for path in show(args.dir, args.out, split=args.split, gif_seconds=args.gif_seconds, log=say):
        print(path)
    return 0


def _cache_list(args) -> int:
    from walkbench.simulation import cache

    rows = cache.entries()
    print(f"cache: {cache.cache_root()}")
    if not rows:
        print("  (empty)")
    for row in rows:
        note = "" if row["ours"] else "  (not written by walkbench: `cache clear` leaves it)"
        about = f"  {row['about']}" if row.get("about") else ""
        print(f"  {row['kind']:<10} {row['key']:<18} {row['bytes'] / 1e6:9.1f} MB  {row['path']}{about}{note}")
    return 0


def _cache_clear(args) -> int:
    from walkbench.simulation import cache

    kinds = sorted({row["kind"] for row in cache.entries()} | set(CACHE_KINDS))
    if args.kind is not None and args.kind not in kinds:
        raise ConfigError(f"unknown --kind {args.kind!r}; known: {', '.join(kinds)}")
    removed, left = cache.clear(args.kind)
    print(f"removed {removed} cached folder(s) from {cache.cache_root()}")
    if left:
        print(
            f"left {len(left)} folder(s) that walkbench did not write (or links): {', '.join(left[:5])}"
            f"{' ...' if len(left) > 5 else ''}"
        )
    return 0


def _add_run(sub) -> None:
    run = sub.add_parser("run", help="train and test one estimator (the thesis protocol)")
    from .harness.spec import run_flags

    for flag in run_flags():  # RunSpec declares them: name, type, default and help
        declared = flag.declared
        if declared.repeatable:
            run.add_argument(flag.option, action="append", default=[], metavar=declared.metavar, help=declared.help)
        elif flag.required:
            run.add_argument(flag.option, required=True, type=flag.type, metavar=declared.metavar, help=declared.help)
        else:
            run.add_argument(
                flag.option, type=flag.type, default=flag.default, metavar=declared.metavar, help=declared.help
            )
    run.add_argument(
        "--force",
        action="store_true",
        help="train again even where the run folder holds a finished run of the same spec, data and code",
    )
    run.set_defaults(func=_run)
    ev = sub.add_parser("eval", help="test a run's saved model on another dataset")
    ev.add_argument("run", help="a run folder written by `bench run`")
    ev.add_argument("--data", required=True, help="a dataset folder")
    ev.set_defaults(func=_eval)
    sub.add_parser("list", help="list the registered estimators").set_defaults(func=_list)
    chk = sub.add_parser("check-estimator", help="run the conformance suite on an estimator")
    chk.add_argument("name", nargs="+", help="one or more registered estimators")
    chk.set_defaults(func=_check)


def _run(args) -> int:
    from .api import run
    from .harness.records import RunResult
    from .harness.spec import from_flags
    from .harness.summary import summary_table

    flags = vars(args)
    spec = from_flags(flags)
    _warn_conflicts(spec.estimator)
    folder = run(spec, progress=True, force=bool(flags.get("force")))
    import json

    print(summary_table(RunResult.from_document(json.loads((folder / "metrics.json").read_text()))))
    print(f"run folder {folder}")
    return 0


def _eval(args) -> int:
    from .harness.runner import evaluate
    from .harness.summary import number

    result = evaluate(args.run, args.data)
    for target, m in result["test"].items():
        print(
            f"{target:<11} mean {number(m['mean'], 8, 4)}  std {number(m['std'], 7, 4)}  std (phys) "
            f"{number(m['std_phys'], 9, 3)}  far {number(m['std_far'], 6, 4)}  near {number(m['std_near'], 6, 4)}"
        )
    print(f"{result['n_test']} test windows of {result['data']}")
    print(f"eval result {result['written']}")
    return 0


def _list(args) -> int:
    from walkbench.estimators import registry

    for name, target in registry.available().items():
        origin = "built-in" if registry.is_builtin(name) else "plugin"
        print(f"{name:<12} {origin:<9} {target}")
    for plugin in registry.conflicts():
        origin = f" (from {plugin.distribution})" if plugin.distribution else ""
        print(f"{plugin.name:<12} {'plugin':<9} {plugin.target}{origin}  refused: {plugin.refused}")
    return 0


def _check(args) -> int:
    from .check import check

    for estimator in args.name:
        _warn_conflicts(estimator)
        passed, declined = check(estimator)
        for name in passed:
            print(f"  ok  {name}")
        for spec in declined:
            print(f"  declined: {spec}")
        print(f"{estimator}: {len(passed)} checks passed" + (f", {len(declined)} spec(s) declined" if declined else ""))
    return 0


def _warn_conflicts(name: str) -> None:
    """One line on stderr for each plugin registered under ``name`` that is refused (say, it shadows a built-in)."""
    from walkbench.estimators import registry

    for plugin in registry.conflicts(name):
        print(
            f"bench: warning: {plugin.label()} is ignored: {plugin.refused}; '{name}' is "
            f"{'the built-in' if registry.is_builtin(name) else 'the first plugin of that name'}",
            file=sys.stderr,
        )


def _add_online(sub) -> None:
    from .harness.walk import WalkSpec

    default = WalkSpec()
    stream = sub.add_parser("stream", help="replay a dataset's test walks sample by sample through a run's model")
    stream.add_argument("run", help="a run folder written by `bench run`")
    stream.add_argument("--data", help="a dataset folder (default: the dataset the run was tested on)")
    stream.add_argument("--mode", help="exact or stateful (default: exact and every mode of the estimator)")
    stream.set_defaults(func=_stream)
    walk = sub.add_parser(
        "walk", help="simulate a new walk (GIF): blind, adapted to the truth, or with a run's model in the loop"
    )
    walk.add_argument("run", nargs="?", help="a run folder written by `bench run` (none: --controller blind or oracle)")
    walk.add_argument("--mode", default=default.mode, help="exact (default) or one of the estimator's modes")
    walk.add_argument(
        "--controller",
        default=default.controller,
        help="blind (default: the estimator only reads), oracle (adapted to the true terrain) or estimated "
        "(adapted to the run's estimate)",
    )
    walk.add_argument("--delay", type=float, default=default.delay, help="s of lag added to the belief (default 0)")
    walk.add_argument("--seconds", type=float, default=default.seconds, help="simulated seconds (default 20)")
    walk.add_argument("--seed", type=int, default=default.seed, help="the seed of the new ground (default 0)")
    walk.add_argument(
        "--slope-max", type=float, help="largest slope magnitude in degrees (default: the dataset's, or the paper's)"
    )
    walk.add_argument(
        "--stiffness",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        help="stiffness range kp in N/m (default: the dataset's, or the paper's)",
    )
    walk.add_argument(
        "--out",
        help="the walk folder (default: a new walk-seedK-... folder in the run folder, or ./walk-seedK-CONTROLLER-N)",
    )
    walk.set_defaults(func=_walk)


def _stream(args) -> int:
    from .harness.online_model import ELAPSED_BLOCK_S, replay_test
    from .harness.summary import number

    data, document = args.data, None
    if data is None:
        from walkbench.simulation.errors import ConfigError

        from .harness.run_folder import read_document

        document = read_document(Path(args.run))  # read once: replay_test checks the run with it
        data = document["spec"].get("dataset")
        if not isinstance(data, str) or not data:
            raise ConfigError(f"{args.run}/metrics.json names no dataset; give one with --data")
    document, results = replay_test(args.run, data, args.mode, document=document)
    print(f"bench stream: {document['estimator']['name']} run {args.run} on the test walks of {data}")
    for result in results:
        print(
            f"mode {result.mode}: latency p50 {number(result.latency_p50_us, 1, 1)} us, p99 "
            f"{number(result.latency_p99_us, 1, 1)} us an update ({result.timed_updates} updates after "
            f"{result.warmup} untimed; {result.conditions.text() if result.conditions else 'one thread'})"
        )
        for error in result.errors:
            print(
                f"  {error.target:<11} error sigma {number(error.std, 7, 4)} normalised, "
                f"{number(error.std_phys, 9, 3)} {error.unit:<4} over {error.samples} samples"
            )
        blocks = f"{ELAPSED_BLOCK_S:g} s"
        print(f"  normalised error sigma by {blocks} of time into the walk (drift shows as a rise):")
        for error in result.errors:
            print(f"  {error.target:<11} " + " ".join(number(v, 6, 3) for v in error.std_by_elapsed))
    return 0


def _walk(args) -> int:
    import time

    from .harness.walk import WalkSpec, walk

    spec = WalkSpec(
        mode=args.mode,
        controller=args.controller,
        delay=args.delay,
        seconds=args.seconds,
        seed=args.seed,
        slope_max=args.slope_max,
        stiffness=tuple(args.stiffness) if args.stiffness is not None else None,
        out=args.out,
    )
    result = walk(args.run, spec)
    summary = result.summary
    fell = f", fell at {result.walk.fall_time:.2f} s" if result.walk.fell else ""
    reader = f"{result.estimator} ({result.mode}) estimating, " if result.estimator else ""
    lag = f" {spec.delay:g} s late" if spec.delay else ""
    print(
        f"bench walk: {reader}controller {result.controller}{lag}, {result.walk.sim_seconds:.1f} s on new "
        f"ground (seed {result.seed}, {result.config_source}){fell}"
    )
    print(
        f"{summary['distance_m']:.1f} m at {summary['speed_mps']:.2f} m/s; real-time factor "
        f"{result.real_time_factor:.1f}x (estimator {100 * result.estimator_share:.1f} % of the loop; "
        f"{result.samples} samples; {summary['clips']} beliefs clipped)"
    )
    from .report.walk_figure import write_walk_figure  # after the walk: it pulls in the plotting libraries

    start = time.perf_counter()
    drawn = write_walk_figure(result.folder, result)
    written = [result.folder / "estimates.parquet", result.folder / "walk.json", *drawn]
    print(f"drawn in {time.perf_counter() - start:.1f} s")
    for path in written:
        print(path)
    return 0


def _add_suite(sub) -> None:
    suite = sub.add_parser("suite", help="run a suite of cells (cached, resumable) and write its report")
    from .harness.suite import known_suites

    suite.add_argument("suite", help=f"a shipped suite ({', '.join(known_suites())}) or a suite .toml file")
    suite.add_argument("--profile", help="quick or paper (default: the suite file's profile, else paper)")
    suite.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="cells in parallel, each with cores/jobs torch threads (default: the suite file's jobs, else 1)",
    )
    suite.add_argument("--backend", default="loky", help="loky (default) or dask")
    suite.add_argument("--address", help="dask scheduler address (default: a LocalCluster)")
    suite.add_argument("--out", help="the suite folder (default: in the cache)")
    suite.add_argument("--force", action="store_true", help="rerun cells that are cached")
    suite.add_argument(
        "--device", help="auto, cpu or cuda: where the torch estimators train (default auto), as bench run's"
    )
    suite.set_defaults(func=_suite)
    report = sub.add_parser("report", help="write report.md and report.html for a suite")
    report.add_argument("suite", help="a suite folder, or a suite name (its folder in the cache)")
    report.add_argument("--profile", help="with a suite name: which profile's folder (default: the one there is)")
    report.set_defaults(func=_report)
    reg = sub.add_parser("regress", help="compare a quick suite's accuracy with the committed baseline")
    reg.add_argument("--baseline", help="the baseline file (default: results/baseline/quick.json of this checkout)")
    reg.add_argument("--update", action="store_true", help="rewrite the baseline, showing the diff")
    reg.add_argument("--out", help="the regress suite's folder (default: in the cache)")
    reg.add_argument("--suite", default="regress", help="the suite to run against the baseline (default: regress)")
    reg.set_defaults(func=_regress)


def _suite(args) -> int:
    from .api import run_suite

    folder = run_suite(
        args.suite,
        profile=args.profile,
        jobs=args.jobs,
        backend=args.backend,
        address=args.address,
        out=args.out,
        force=args.force,
        device=args.device,
        progress=True,
    )
    from .report.report import write_report  # imported after the checks: it pulls in the plotting libraries

    md, html = write_report(folder)
    print(f"suite folder {folder}\nreport {md}\nreport {html}")
    from .harness.suite_runner import failed_cells

    failed = failed_cells(folder)
    if failed:  # the suite went on past them; its exit code says that it did not all succeed
        listed = "; ".join(f"{c['name']} ({c.get('error') or 'failed'})" for c in failed)
        print(f"bench: {len(failed)} cell(s) failed: {listed}", file=sys.stderr)
        return 1
    return 0


def _report(args) -> int:
    from .report.report import find_suite_folder, write_report

    folder = find_suite_folder(args.suite, args.profile)
    md, html = write_report(folder)  # it claims the folder before it writes anything
    print(f"report {md}\nreport {html}")
    return 0


def _regress(args) -> int:
    from .harness.regress import regress

    return regress(args.baseline, update=args.update, out=args.out, suite=args.suite)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_run(sub)
    _add_online(sub)
    _add_suite(sub)
    _add_data(sub)
    _add_cache(sub)
    return parser


class _SigtermAsInterrupt:
    """While active, SIGTERM raises KeyboardInterrupt: the Ctrl-C path, where finished work is kept
    and worker processes are stopped. ``received`` says whether it fired (exit code 143, not 130)."""

    def __enter__(self):
        import signal
        import threading

        self.received, self._previous = False, None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._handle)
        return self

    def _handle(self, signum, frame):
        self.received = True
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)
        return False


def _one_line(text: object) -> str:
    """An error message as one line: a line break inside a value (a flag's, a path's) shown as ``\\n``."""
    return str(text).replace("\r", "\\r").replace("\n", "\\n")


def _tolerant_streams() -> None:
    """stdout and stderr that print any path: a character their encoding lacks comes out escaped
    (a terminal set to ASCII would otherwise end the command in a UnicodeEncodeError traceback)."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(errors="backslashreplace")


def main(argv=None) -> int:
    _tolerant_streams()
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a bad flag (2, one line already printed)
        return exc.code if isinstance(exc.code, int) else 2
    with _SigtermAsInterrupt() as sigterm:
        return _dispatch(args, sigterm)


def _dispatch(args, sigterm: _SigtermAsInterrupt) -> int:
    from walkbench.simulation.errors import GenerationInterrupted

    try:
        return args.func(args)
    except AssertionError as exc:  # a conformance check failed
        print(f"bench: check failed: {_one_line(exc)}", file=sys.stderr)
        return 1
    except WalkbenchError as exc:
        from .harness.runner import EstimatorFailed

        print(f"bench: error: {_one_line(exc)}", file=sys.stderr)
        return 1 if isinstance(exc, EstimatorFailed) else 2
    except OSError as exc:  # the file system refused a path or a write (a name too long, a full disk)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"bench: error: {_one_line(f'{exc.strerror or type(exc).__name__}{where}')}", file=sys.stderr)
        return 2
    except GenerationInterrupted as exc:
        print(
            f"bench: interrupted: {exc.kept} of {exc.total} walks are kept ({exc.folder}); "
            f"run the same command again to resume",
            file=sys.stderr,
        )
        return 143 if sigterm.received else 130
    except KeyboardInterrupt:
        print("bench: interrupted", file=sys.stderr)
        return 143 if sigterm.received else 130


if __name__ == "__main__":
    sys.exit(main())
