"""What the harness costs and saves: an LSTM epoch in ``bench run``'s training loop against a bare
eager float32 PyTorch loop, and one streaming ``predict`` against the bare model's forward call,
timed side by side in one run.

    python benchmarks/perf/harness_bench.py [--data DIR] [--repeats 3] [--threads 2]

Each repeat times three epochs of the same model (2 x LSTM 128 + two heads) on batches of 32
windows of 30 samples, 530 batches: the bare loop, the harness's loop in float32, and the
harness's loop at the LSTM's default precision (``auto``: bfloat16 mixed precision where the CPU
has it natively, else float32; the line says which). Targets: the float32 ratio harness / bare
<= 1.1 (the harness costs nothing), the default's speed-up bare / harness >= 1.5 where bfloat16 is
native; streaming ratio <= 2. The bare loop draws its batches from windows materialised up front
as one tensor, so it pays nothing for windowing. The harness epochs are timed without their
validation pass (reported separately).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch


def bare_epoch(module, windows: torch.Tensor, labels: torch.Tensor, batches: int, seed: int) -> float:
    generator = torch.Generator().manual_seed(seed)
    optimizer = torch.optim.RMSprop(module.parameters(), lr=1e-3, alpha=0.9, eps=1e-7)
    module.train()
    start = time.perf_counter()
    for _ in range(batches):
        index = torch.randint(0, len(windows), (32,), generator=generator)
        optimizer.zero_grad(set_to_none=True)
        error = (module(windows[index]) - labels[index]) ** 2
        loss = error.reshape(-1, error.shape[-1]).mean(dim=0).sum()
        loss.backward()
        optimizer.step()
    return time.perf_counter() - start


def main(argv=None) -> int:
    from walkbench.estimators._torch import RecurrentNet, fit_module
    from walkbench.estimators.lstm import LSTM
    from walkbench.estimators.precision import resolve_precision
    from walkbench.estimators.protocol import TrainingProtocol
    from walkbench.harness.data import load_splits
    from walkbench.simulation.dataset import generate, make_config

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="dataset folder (default: the paper dataset, made or reused)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    folder = args.data or generate(make_config("paper"), jobs=2)
    splits = load_splits(folder, window=30)
    train, val = splits.train, splits.val
    pool = train.evenly_spaced(20000)
    windows = torch.from_numpy(np.asarray(pool.X))
    labels = torch.from_numpy(np.asarray(pool.y_seq))
    device = torch.device("cpu")
    default = resolve_precision(LSTM().precision, device)
    ours, fast, bare, val_seconds = [], [], [], []

    def harness_epoch(seed: int, precision: str) -> dict:
        torch.manual_seed(seed)
        module = RecurrentNet("lstm", train.n_features, 128, train.n_targets, 0.2)
        return fit_module(
            module,
            train,
            val,
            many_to_many=True,
            epochs=1,
            patience=1,
            batches_per_epoch=530,
            batch_size=32,
            protocol=TrainingProtocol(),
            seed=seed,
            val_windows=4000,
            device=device,
            precision=precision,
        )

    for r in range(args.repeats):
        history = harness_epoch(r, "float32")
        ours.append(history["train_seconds"][0])
        val_seconds.append(history["val_seconds"][0])
        fast.append(harness_epoch(r, default)["train_seconds"][0])
        torch.manual_seed(r)
        module = RecurrentNet("lstm", train.n_features, 128, train.n_targets, 0.2)
        bare.append(bare_epoch(module, windows, labels, 530, r))
        print(
            f"repeat {r + 1}: bare epoch {bare[-1]:.2f} s; harness float32 {ours[-1]:.2f} s "
            f"(+ validation {val_seconds[-1]:.2f} s), ratio {ours[-1] / bare[-1]:.3f}; harness default "
            f"({default}) {fast[-1]:.2f} s, speed-up {bare[-1] / fast[-1]:.2f}x",
            flush=True,
        )
    ratios = [a / b for a, b in zip(ours, bare)]
    print(f"epoch ratio harness float32 / bare: min {min(ratios):.3f}, median {statistics.median(ratios):.3f}")
    speedups = [b / a for a, b in zip(fast, bare)]
    print(
        f"speed-up bare / harness default ({default}): min {min(speedups):.2f}x, "
        f"median {statistics.median(speedups):.2f}x"
    )

    estimator = LSTM(epochs=1, batches_per_epoch=5, val_windows=100).fit(train, val)
    test = splits.test.evenly_spaced(500)
    one = [np.asarray(test.X[k])[None] for k in range(len(test))]
    tensors = [torch.from_numpy(w) for w in one]
    ours_us, bare_us = [], []
    fitted = estimator.module_
    for window, tensor in zip(one, tensors):
        start = time.perf_counter()
        estimator.predict(window)
        middle = time.perf_counter()
        with torch.inference_mode():
            fitted(tensor)
        ours_us.append((middle - start) * 1e6)
        bare_us.append((time.perf_counter() - middle) * 1e6)
    ratio = statistics.median(ours_us) / statistics.median(bare_us)
    print(
        f"streaming predict: {statistics.median(ours_us):.0f} us a window, bare forward "
        f"{statistics.median(bare_us):.0f} us, ratio {ratio:.3f} (min over windows: "
        f"{min(ours_us):.0f} / {min(bare_us):.0f} us)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
