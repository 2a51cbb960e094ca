"""What streaming costs: each estimator's latency per sample in every mode, on one thread, and how
far its ``exact`` mode is from ``predict``.

    python benchmarks/perf/stream_bench.py [RUN_FOLDER ...] [--samples 300] [--warmup 50] [--check 150]

Without run folders it fits every built-in estimator on the quick profile's dataset (made or
reused) with its ``quick_params`` at window 30; with them it loads each run's model and streams
its dataset's first test walk. For each estimator and each mode (``exact`` and its
``stream_modes``): the p50 and p99 of ``--samples`` timed updates after ``--warmup`` untimed ones
(``walkbench.estimators.stream.latency_us``; torch and the BLAS held to one thread), and for ``exact`` the
largest difference to ``predict`` over the first ``--check`` windows of the walk, one window at a
time (``1 window``: should be 0) and all of them batched (``batched``: float rounding); and each
mode's error sigma per target (slope/compliance, normalised) over the whole walk from its
``window``-th sample on, the same samples for every mode. Prints a table and the CPU model.
"""

from __future__ import annotations

import argparse
import platform
from pathlib import Path

import numpy as np

from walkbench.estimators.base import BaseEstimator


def cpu_model() -> str:
    """The CPU's model name, from /proc/cpuinfo where there is one."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def first_walk(test) -> tuple[np.ndarray, np.ndarray]:
    """A window set's first walk: its z-scored samples ``(n, n_features)`` and labels ``(n, n_targets)``."""
    a, b = test.walk_starts[0], test.walk_starts[1]
    return test.features[a:b], test.targets[a:b]


def quick_models(window: int) -> list[tuple[str, BaseEstimator, tuple[np.ndarray, np.ndarray]]]:
    """Every built-in estimator fitted with its quick_params on the quick dataset, and its first test walk."""
    from walkbench.estimators import registry
    from walkbench.estimators.base import fit_estimator
    from walkbench.harness.data import load_splits
    from walkbench.simulation.dataset import generate, make_config

    folder = generate(make_config("quick"), jobs=1)
    splits = load_splits(folder, window=window)
    walk = first_walk(splits.test)
    models = []
    for name in registry.BUILTIN:
        cls = registry.load(name)
        estimator = cls(**cls.quick_params())
        print(f"fitting {name} (quick_params) ...", flush=True)
        models.append((name, fit_estimator(estimator, splits.train, splits.val), walk))
    return models


def run_models(folders: list[str]) -> list[tuple[str, BaseEstimator, tuple[np.ndarray, np.ndarray]]]:
    """Each run folder's saved model and its dataset's first test walk."""
    from walkbench.estimators import registry
    from walkbench.harness.data import load_splits
    from walkbench.harness.run_folder import load_model, read_document

    models = []
    for folder in map(Path, folders):
        document = read_document(folder)
        spec = document["spec"]
        estimator = load_model(registry.load(document["estimator"]["name"]), folder / "model")
        selection = {key: spec[key] for key in ("window", "features", "targets")}
        walk = first_walk(load_splits(document["dataset"], **selection).test)
        models.append((f"{document['estimator']['name']} ({folder.name})", estimator, walk))
    return models


def exact_differences(estimator, walk: np.ndarray, n_check: int) -> tuple[float, float]:
    """Largest |exact stream - predict| over the walk's first ``n_check`` windows: one at a time, batched."""
    window = estimator.input_shape_.window
    samples = walk[: window - 1 + n_check]
    streamer = estimator.stream("exact")
    streamer.reset()
    streamed = np.array([streamer.update(s).mean for s in samples])[window - 1 :]
    windows = np.lib.stride_tricks.sliding_window_view(samples, window, axis=0).transpose(0, 2, 1)
    windows = np.ascontiguousarray(windows)
    single = np.array([np.asarray(estimator.predict(w[None]), np.float64)[0] for w in windows])
    batched = np.asarray(estimator.predict(windows), np.float64)
    return float(np.abs(streamed - single).max()), float(np.abs(streamed - batched).max())


def error_sigma(streamer, walk: np.ndarray, labels: np.ndarray, first: int) -> str:
    """The streamed estimates' error sigma per target over the walk from sample ``first`` on, as ``s/c``."""
    streamer.reset()
    estimates = np.array([streamer.update(s).mean for s in walk])
    return "/".join(f"{v:.3f}" for v in (estimates - labels)[first:].std(axis=0))


def main(argv=None) -> int:
    import torch
    from threadpoolctl import threadpool_limits

    from walkbench.estimators.stream import latency_us

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*", help="run folders (default: quick models of every built-in)")
    parser.add_argument("--samples", type=int, default=300, help="timed updates a mode")
    parser.add_argument("--warmup", type=int, default=50, help="untimed updates first")
    parser.add_argument("--check", type=int, default=150, help="windows compared with predict")
    parser.add_argument("--window", type=int, default=30, help="window of the quick models")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rows = []
    with threadpool_limits(1):
        models = run_models(args.runs) if args.runs else quick_models(args.window)
        for name, estimator, (walk, labels) in models:
            samples = walk[: args.warmup + args.samples]
            assert estimator.input_shape_ is not None  # fitted through fit_estimator, or saved with it
            first = estimator.input_shape_.window - 1  # the first sample with a full window
            single, batched = exact_differences(estimator, walk, args.check)
            for mode in dict.fromkeys(("exact", *estimator.stream_modes)):
                times = latency_us(estimator.stream(mode), samples, warmup=args.warmup)
                p50, p99 = np.percentile(times, [50, 99])
                diffs = (f"{single:.2g}", f"{batched:.2g}") if mode == "exact" else ("", "")
                sigma = error_sigma(estimator.stream(mode), walk, labels, first)
                rows.append((name, mode, f"{p50:.0f}", f"{p99:.0f}", str(len(times)), *diffs, sigma))
                print(f"  {name} {mode}: p50 {p50:.0f} us", flush=True)
    header = ("estimator", "mode", "p50 us", "p99 us", "updates", "exact-predict 1 window", "batched", "error sigma")
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]
    print(f"\nCPU: {cpu_model()}; torch {torch.__version__}, one thread; {len(walk)} samples in the walk")
    for row in (header, tuple("-" * w for w in widths), *rows):
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
