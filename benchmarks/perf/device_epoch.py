"""LSTM training epochs on the CPU against a CUDA GPU, from a window array: needs only torch and numpy
(and the checkout's ``estimators`` package, which needs nothing else).

    python benchmarks/perf/device_epoch.py --export windows.npz     # here: windows of the paper dataset
    python benchmarks/perf/device_epoch.py windows.npz [--epochs 2]  # anywhere torch runs: the timings

The export writes 11,000 training windows of 30 samples (features and the per-step labels, float32:
about 60 MiB) evenly spaced over the paper dataset's training walks. The timing part reads them
and, on each device there is (the CPU, and CUDA when torch sees a GPU), in float32 and in bfloat16
mixed precision, trains the thesis's network (2 x LSTM 128 + two heads) with its protocol
(RMSprop, batches of 32, 530 batches an epoch) for ``--epochs`` epochs after one warm-up epoch,
and prints the seconds an epoch took and each one's speed-up over the CPU in float32.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

WINDOWS = 11_000


def export(path: Path) -> None:
    from walkbench.harness.data import load_splits
    from walkbench.simulation.dataset import generate, make_config

    splits = load_splits(generate(make_config("paper"), jobs=2), window=30)
    pool = splits.train.evenly_spaced(WINDOWS)
    x, y = np.asarray(pool.X, dtype=np.float32), np.asarray(pool.y_seq, dtype=np.float32)
    np.savez(path, x=x, y=y)
    print(f"{path}: x {x.shape}, y {y.shape}, {(x.nbytes + y.nbytes) / 2**20:.1f} MiB")


def epoch_seconds(x: torch.Tensor, y: torch.Tensor, device: torch.device, precision: str, epochs: int) -> list[float]:
    """Seconds of each of ``epochs`` epochs after a warm-up one."""
    from walkbench.estimators._torch import RecurrentNet, _loss
    from walkbench.estimators.precision import training_precision
    from walkbench.estimators.protocol import TrainingProtocol, Updater

    torch.manual_seed(0)
    module = RecurrentNet("lstm", x.shape[2], 128, y.shape[2], 0.2).to(device)
    updater = Updater(module, TrainingProtocol(), epochs=epochs + 1, batches_per_epoch=530)
    generator = torch.Generator().manual_seed(0)
    x, y = x.to(device), y.to(device)
    out = []
    for _ in range(epochs + 1):
        if device.type == "cuda":
            torch.cuda.synchronize()
        start = time.perf_counter()
        for _ in range(530):
            index = torch.randint(0, len(x), (32,), generator=generator).to(device)
            updater.zero_grad()
            with training_precision(precision, device):
                prediction = module(x[index])
            loss = _loss(prediction.float(), y[index])
            loss.backward()
            updater.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        out.append(time.perf_counter() - start)
    return out[1:]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("windows", nargs="?", help="the npz --export wrote")
    parser.add_argument("--export", metavar="PATH", help="write the window array here and stop")
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    args = parser.parse_args(argv)
    if args.export:
        export(Path(args.export))
        return 0
    if not args.windows:
        parser.error("give the window array (or --export PATH to write one)")
    if args.threads:
        torch.set_num_threads(args.threads)
    data = np.load(args.windows)
    x, y = torch.from_numpy(data["x"]), torch.from_numpy(data["y"])
    print(f"torch {torch.__version__}, python {sys.version.split()[0]}, {torch.get_num_threads()} CPU threads")
    devices = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
    if len(devices) > 1:
        print(f"GPU: {torch.cuda.get_device_name(0)}")
    reference = None
    for device in devices:
        for precision in ("float32", "bfloat16"):
            seconds = statistics.median(epoch_seconds(x, y, device, precision, args.epochs))
            reference = reference or seconds
            speedup = reference / seconds
            print(f"{device.type:>4} {precision:>8}: {seconds:6.2f} s an epoch, {speedup:5.2f}x", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
