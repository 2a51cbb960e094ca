"""MiniRocket's test σ against the number of training windows its ridge regression is fitted on.

    python benchmarks/perf/rocket_subsample.py [--data DIR] [--sizes 1000 2000 4000 8000] [--threads 1]

The estimator fits its ridge on ``max_train`` windows evenly spaced over the training walks (its
cost is linear in them: the normal equations accumulated in chunks, then one eigendecomposition of
the features' correlation matrix). This script fits it at each size on the same data (window 30,
all features, both targets) and prints the test σ on the 2,000 test windows ``bench run`` scores,
the chosen penalties and the seconds the fit took: the default size should sit where σ has
stopped falling.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv=None) -> int:
    from walkbench.estimators.base import fit_estimator
    from walkbench.estimators.rocket import Rocket
    from walkbench.harness.data import load_splits
    from walkbench.harness.runner import TEST_WINDOWS
    from walkbench.simulation.dataset import generate, make_config
    from walkbench.simulation.vocabulary import TARGETS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="dataset folder (default: the paper dataset, made or reused)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 4000, 8000])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--window", type=int, default=30)
    args = parser.parse_args(argv)
    folder = args.data or generate(make_config("paper"), jobs=2)
    splits = load_splits(folder, window=args.window)
    test = splits.test.evenly_spaced(TEST_WINDOWS)
    print(f"{len(splits.train.ends)} training windows; {len(test.ends)} test windows; window {args.window}")
    print("max_train  " + "  ".join(f"{t} σ" for t in TARGETS) + "  alphas  fit s  predict s")
    for size in args.sizes:
        start = time.perf_counter()
        model = fit_estimator(Rocket(max_train=size, threads=args.threads), splits.train, splits.val)
        fitted = time.perf_counter() - start
        prediction = model.predict(test.X)
        predicted = time.perf_counter() - start - fitted
        sigma = (prediction - test.y).std(axis=0)
        print(
            f"{model.n_train_:>9}  "
            + "  ".join(f"{s:.4f}" for s in sigma)
            + f"  {'/'.join(f'{a:g}' for a in np.atleast_1d(model.alpha_))}  {fitted:.1f}  {predicted:.1f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
