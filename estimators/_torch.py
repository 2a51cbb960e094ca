"""What the neural estimators share: their torch modules, one training loop, saving and predicting.

Training follows the thesis (sections 4.3.2, 5.1): MSE summed over the targets, RMSprop (Keras
defaults: learning rate 1e-3, rho 0.9, eps 1e-7), batches of 32 windows drawn uniformly from the
training walks, 530 batches an epoch, early stopping with a patience of 10 epochs on the
validation loss, at most 40 epochs, and the weights with the lowest validation loss kept. The
optimiser, a learning-rate schedule and gradient clipping are parameters
(``walkbench.estimators.protocol``); their defaults are the thesis's. Training-time augmentation
(``aug_dropout``, ``aug_noise``, ``aug_drift``: sensors that die, read noisy or drift, and
``aug_groups``: which sensors may die) changes the
training batches only and is off by default (``walkbench.estimators.augment``).
Recurrent nets train many-to-many (the loss over every step of the window) and are tested
many-to-one (the last step). The validation loss is the MSE over every step of ``val_windows``
evenly spaced validation windows (all of them if fewer), summed over the targets.

``threads`` is torch's intra-op thread count while the estimator works: ``fit`` and ``predict`` set
it, and put the caller's count back when they return, so nothing outside the estimator (another
estimator of the same process, the caller's own torch code) inherits it. ``None`` leaves torch's
setting as it is. ``device`` (``auto``, ``cpu``, ``cuda``) is where the module trains and predicts:
``auto`` takes a CUDA GPU when torch sees one; whatever it trained on, a fitted model predicts and
streams on the CPU. ``precision``
(``auto``, ``float32``, ``bfloat16``) is the training forward pass's arithmetic
(``walkbench.estimators.precision``: ``auto`` is bfloat16 mixed precision where the hardware has it natively);
validation and prediction are float32. The predictive sigma is calibrated on validation windows
after training (``walkbench.estimators.uncertainty``); with ``sigma_novelty`` it also widens when the
sensors read unlike any training walk (``walkbench.estimators.novelty``; off by default).
"""

from __future__ import annotations

import contextlib
import copy
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from . import augment
from .augment import Augmentation, Augmenter
from .base import NotFittedError, PointEstimator, Progress, ProgressBar, load_arrays, save_arrays, spec_value
from .params import InvalidParameter, in_range, one_of
from .precision import PRECISIONS, resolve_precision, training_precision
from .protocol import OPTIMIZERS, SCHEDULES, TrainingProtocol, Updater
from .shape import InputShape
from .windows import Windows, WindowSet, iter_windows

#: Most threads ``threads`` may ask for (the run flag ``--threads`` has the same bound).
MAX_THREADS = 1024
DEVICES = ("auto", "cpu", "cuda")


def resolve_device(device: str) -> torch.device:
    """``auto`` -> ``cuda`` when torch sees a CUDA GPU, else ``cpu``; ``cuda`` without one is an error."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("device='cuda' but torch sees no CUDA GPU (use 'auto' or 'cpu')")
    return torch.device(device)


class RecurrentNet(nn.Module):
    """Two recurrent layers of ``width`` units, then one Dense(width, ReLU) -> linear head per target."""

    def __init__(self, cell: str, n_features: int, width: int, n_targets: int, dropout: float):
        super().__init__()
        rnn = {"lstm": nn.LSTM, "gru": nn.GRU}[cell]
        self.input_dropout = nn.Dropout(dropout)
        self.rnn = rnn(n_features, width, num_layers=2, batch_first=True, dropout=dropout)
        self.heads = nn.ModuleList(
            nn.Sequential(nn.Linear(width, width), nn.ReLU(), nn.Linear(width, 1)) for _ in range(n_targets)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, window, features) -> (batch, window, targets)."""
        hidden, _ = self.rnn(self.input_dropout(x))
        return torch.cat([head(hidden) for head in self.heads], dim=-1)


class WindowMLP(nn.Module):
    """A feed-forward net on the flattened window: two hidden layers of ``width`` ReLU units."""

    def __init__(self, window: int, n_features: int, width: int, n_targets: int, dropout: float):
        super().__init__()
        self.body = nn.Sequential(
            nn.Flatten(),
            nn.Linear(window * n_features, width),
            nn.ReLU(),
            nn.Dropout(dropout),
            nn.Linear(width, width),
            nn.ReLU(),
            nn.Dropout(dropout),
        )
        self.heads = nn.ModuleList(nn.Linear(width, 1) for _ in range(n_targets))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, window, features) -> (batch, targets): the last step only."""
        hidden = self.body(x)
        return torch.cat([head(hidden) for head in self.heads], dim=-1)


#: How ``count_parameters`` counts, written beside the count into ``metrics.json``.
PARAMETER_COUNTING = "PyTorch (LSTM/GRU keep two bias vectors a gate)"


def count_parameters(module: nn.Module) -> int:
    """Trainable parameters as PyTorch counts them (its LSTM and GRU keep two bias vectors a gate)."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


@contextlib.contextmanager
def torch_threads(threads: int | None) -> Iterator[None]:
    """Run the block with torch on ``threads`` intra-op threads and restore the count after
    (``None``, or the count already in effect: nothing is changed)."""
    before = torch.get_num_threads()
    if threads is None or threads == before:
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _loss(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """MSE over batch (and steps), summed over targets."""
    error = (prediction - target) ** 2
    return error.reshape(-1, error.shape[-1]).mean(dim=0).sum()


#: What ``fit_module``'s history records of each epoch, besides its learning rate.
_EPOCH = ("train_loss", "val_loss", "train_seconds", "val_seconds")


def fit_module(
    module: nn.Module,
    train: WindowSet,
    val: WindowSet,
    *,
    many_to_many: bool,
    epochs: int,
    patience: int,
    batches_per_epoch: int,
    batch_size: int,
    protocol: TrainingProtocol,
    seed: int,
    val_windows: int,
    device: torch.device | None = None,
    precision: str = "float32",
    progress: Progress = False,
    label: str = "",
    augmentation: Augmentation | None = None,
) -> dict[str, Any]:
    """Train ``module`` in place (on ``device``, default the CPU; the forward pass in ``precision``,
    ``float32`` or ``bfloat16``; the training batches changed by ``augmentation``, none by default);
    load the best-validation weights; return the history.
    ``progress``: ``False``, ``True`` (a tqdm bar) or the harness's ``progress(total, desc, unit)``."""
    device = device or torch.device("cpu")
    module.to(device)
    rng = np.random.default_rng(seed)
    updater = Updater(module, protocol, epochs=epochs, batches_per_epoch=batches_per_epoch, patience=patience)
    val_set = val.evenly_spaced(val_windows)
    val_x = torch.from_numpy(np.asarray(val_set.X)).to(device)
    val_y = torch.from_numpy(np.asarray(val_set.y_seq) if many_to_many else val_set.y).to(device)
    history: dict[str, Any] = {"train_loss": [], "val_loss": [], "lr": [], "train_seconds": [], "val_seconds": []}
    best, best_state, since_best = float("inf"), None, 0
    bar = _epoch_bar(progress, epochs, label or "epochs")
    augmenter = Augmenter(augmentation or Augmentation(), train, seed)
    batches = _Batches(train, rng, batch_size, batches_per_epoch, many_to_many, device, augmenter)
    for _ in range(epochs):
        start = time.perf_counter()
        history["lr"].append(updater.lr)  # the epoch's first step's
        train_loss = _train_epoch(module, updater, batches, precision)
        trained = time.perf_counter()
        val_loss = evaluate(module, val_x, val_y)
        updater.end_epoch(val_loss)
        for name, value in zip(_EPOCH, (train_loss, val_loss, trained - start, time.perf_counter() - trained)):
            history[name].append(value)
        bar.set_postfix(val=f"{val_loss:.4f}")
        bar.update()
        if val_loss < best:
            best, best_state, since_best = val_loss, copy.deepcopy(module.state_dict()), 0
        else:
            since_best += 1
            if since_best >= patience:
                break
    bar.close()
    if best_state is not None:
        module.load_state_dict(best_state)
    module.eval()
    history["best_epoch"] = int(np.argmin(history["val_loss"])) + 1
    history["best_val_loss"] = float(best)
    return history


@dataclass(frozen=True)
class _Batches:
    """Where an epoch's random training batches come from: ``count`` batches of ``size`` windows
    drawn from ``train`` with ``rng``, labelled at every step (``many_to_many``) or at the last."""

    train: WindowSet
    rng: np.random.Generator
    size: int
    count: int
    many_to_many: bool
    device: torch.device
    augmenter: Augmenter  # changes the training batches (not at all with every option off)


def _train_epoch(module: nn.Module, updater: Updater, batches: _Batches, precision: str) -> float:
    """One epoch of updates on random batches; the mean training loss over its batches."""
    module.train()
    train, device = batches.train, batches.device
    total = torch.zeros((), dtype=torch.float64, device=device)  # no sync a batch
    for _ in range(batches.count):
        index = train.sample(batches.rng, batches.size)
        x = torch.from_numpy(batches.augmenter(train.X[index])).to(device, non_blocking=True)
        labels = train.y_seq[index] if batches.many_to_many else train.y[index]
        y = torch.from_numpy(labels).to(device, non_blocking=True)
        updater.zero_grad()
        with training_precision(precision, device):
            out = module(x)
        loss = _loss(out.float(), y)
        loss.backward()
        updater.step()
        total += loss.detach()
    return float(total) / batches.count


def _epoch_bar(progress: Progress, epochs: int, desc: str) -> ProgressBar:
    """The harness's bar when it passed one (plain lines off a terminal), else tqdm on or off."""
    if callable(progress):
        return progress(epochs, f"{desc} epochs", "epoch")
    from tqdm.auto import tqdm

    return tqdm(total=epochs, desc=desc, unit="epoch", disable=not progress, leave=False)


def evaluate(module: nn.Module, x: torch.Tensor, y: torch.Tensor, chunk: int = 2048) -> float:
    """The loss over all of ``x`` (in chunks), in eval mode."""
    module.eval()
    sums: torch.Tensor | None = None
    with torch.inference_mode():
        for start in range(0, len(x), chunk):
            error = (module(x[start : start + chunk]) - y[start : start + chunk]) ** 2
            part = error.reshape(-1, error.shape[-1]).sum(dim=0)
            sums = part if sums is None else sums + part
    if sums is None:
        raise ValueError("no window to compute the validation loss on")
    steps = y[..., 0].numel()
    return float((sums / steps).sum())


class TorchEstimator(PointEstimator):
    """Shared fit / predict / save for the neural estimators; subclasses build the module."""

    trains_in_epochs = True
    n_params_counting = PARAMETER_COUNTING
    many_to_many = True
    # Upper bounds catch a typo (an extra zero) that would train for days or exhaust memory.
    param_checks = {
        "width": (in_range(1, 4096), "in [1, 4096]"),
        "dropout": (in_range(0.0, 1.0, high_open=True), "in [0, 1)"),
        "lr": (lambda v: 0 < v <= 10.0, "in (0, 10]"),
        "batch_size": (in_range(1, 65536), "in [1, 65536]"),
        "batches_per_epoch": (in_range(1, 1_000_000), "in [1, 1000000]"),
        "epochs": (in_range(1, 100_000), "in [1, 100000]"),
        "patience": (in_range(1, 100_000), "in [1, 100000]"),
        "val_windows": (in_range(1, 10_000_000), "in [1, 10000000]"),
        "threads": (in_range(1, MAX_THREADS), f"in [1, {MAX_THREADS}]"),
        "optimizer": (one_of(*OPTIMIZERS), f"one of {', '.join(OPTIMIZERS)}"),
        "weight_decay": (in_range(0.0, 1.0), "in [0, 1]"),
        "schedule": (one_of(*SCHEDULES), f"one of {', '.join(SCHEDULES)}"),
        "clip": (lambda v: 0 <= v <= 1e6, "in [0, 1e6] (0: no clipping)"),
        "device": (one_of(*DEVICES), f"one of {', '.join(DEVICES)}"),
        "precision": (one_of(*PRECISIONS), f"one of {', '.join(PRECISIONS)}"),
        **augment.CHECKS,
    }

    def __init__(
        self,
        *,
        width: int = 128,
        dropout: float = 0.2,
        lr: float = 1e-3,
        batch_size: int = 32,
        batches_per_epoch: int = 530,
        epochs: int = 40,
        patience: int = 10,
        val_windows: int = 4000,
        optimizer: str = "rmsprop",
        weight_decay: float = 0.0,
        schedule: str = "none",
        clip: float = 0.0,
        seed: int = 0,
        threads: int | None = None,
        device: str = "auto",
        precision: str = "auto",
        aug_dropout: float = 0.0,
        aug_noise: float = 0.0,
        aug_drift: float = 0.0,
        aug_groups: str = "all",
        sigma_novelty: bool = False,
    ):
        self.width = width
        self.dropout = dropout
        self.lr = lr
        self.batch_size = batch_size
        self.batches_per_epoch = batches_per_epoch
        self.epochs = epochs
        self.patience = patience
        self.val_windows = val_windows
        self.optimizer = optimizer
        self.weight_decay = weight_decay
        self.schedule = schedule
        self.clip = clip
        self.seed = seed
        self.threads = threads  # torch threads while fitting and predicting; None: torch's own setting
        self.device = device
        self.precision = precision
        self.aug_dropout = aug_dropout
        self.aug_noise = aug_noise
        self.aug_drift = aug_drift
        self.aug_groups = aug_groups
        self.sigma_novelty = sigma_novelty  # widen sigma by the input's novelty (estimators/novelty.py)

    @property
    def protocol(self) -> TrainingProtocol:
        """The training protocol these parameters describe (the thesis's by default)."""
        return TrainingProtocol(
            optimizer=self.optimizer,
            lr=self.lr,
            weight_decay=self.weight_decay,
            schedule=self.schedule,
            clip=self.clip,
        )

    @property
    def augmentation(self) -> Augmentation:
        """The training batches' augmentation these parameters describe (none by default)."""
        return Augmentation(
            dropout=self.aug_dropout, noise=self.aug_noise, drift=self.aug_drift, groups=self.aug_groups
        )

    def _build(self, window: int, n_features: int, n_targets: int) -> nn.Module:
        raise NotImplementedError

    @classmethod
    def validate_params(cls, params: dict[str, Any]) -> None:
        """The types and ranges, and ``precision=bfloat16`` only where the device has it natively."""
        super().validate_params(params)
        device = params.get("device", "auto")
        if params.get("precision") != "bfloat16" or (device == "cuda" and not torch.cuda.is_available()):
            return  # a missing GPU is the device flag's own error
        try:
            resolve_precision("bfloat16", resolve_device(device))
        except ValueError as exc:
            raise InvalidParameter(str(exc)) from None

    @classmethod
    def test_params(cls) -> dict[str, Any]:
        # The CPU: CUDA's recurrent and convolution kernels are not deterministic, and the
        # conformance suite checks that one seed gives one model.
        return {"width": 8, "epochs": 2, "patience": 2, "batches_per_epoch": 4, "val_windows": 64, "device": "cpu"}

    @classmethod
    def quick_params(cls) -> dict[str, Any]:
        return {"epochs": 3, "patience": 3, "batches_per_epoch": 40, "val_windows": 500}

    def skip(self, spec: Any) -> tuple[bool, str | None]:
        width = spec_value(spec, "width")
        if width is not None and width < 1:
            return True, f"width must be at least 1, got {width}"
        return False, None

    def fit(self, train: WindowSet, val: WindowSet, *, progress: Progress = False) -> TorchEstimator:
        self.input_shape_ = InputShape(train.window, train.n_features, train.n_targets)
        self.novelty_ = None  # a refit without sigma_novelty keeps no widening of an earlier fit
        device = resolve_device(self.device)
        precision = resolve_precision(self.precision, device)
        # Initial weights and dropout masks come from torch's global generator: seed a private
        # fork of it, so the same seed gives the same model and the caller's state is untouched.
        # fork_rng forks the GPUs' generators too unless told which: none for a fit on the CPU.
        with torch_threads(self.threads), torch.random.fork_rng(devices=[] if device.type == "cpu" else None):
            torch.manual_seed(self.seed)
            self.module_ = self._build(*self.input_shape_)
            self.history_ = fit_module(
                self.module_,
                train,
                val,
                many_to_many=self.many_to_many,
                epochs=self.epochs,
                patience=self.patience,
                batches_per_epoch=self.batches_per_epoch,
                batch_size=self.batch_size,
                protocol=self.protocol,
                seed=self.seed,
                val_windows=self.val_windows,
                device=device,
                precision=precision,
                progress=progress,
                label=self.name,
                augmentation=self.augmentation,
            )
        self.best_val_loss_ = self.history_["best_val_loss"]
        # It predicts and streams on the CPU wherever it trained, as it will once saved and loaded,
        # so a run's test metrics are what `bench eval` of its saved model gives.
        self.module_.to("cpu")
        self.device_ = str(device)
        self.precision_ = precision
        self.fitted_ = True
        self._calibrate(val)
        if self.sigma_novelty:
            self._fit_novelty(train, val, seed=self.seed)
        return self

    def _shape(self) -> InputShape:
        """The shape the model was fitted on: ``input_shape_``, its one record."""
        if self.input_shape_ is None:
            raise NotFittedError(f"{type(self).__name__} is not fitted")
        return self.input_shape_

    @property
    def n_params_(self) -> int | None:
        module = getattr(self, "module_", None)
        return None if module is None else count_parameters(module)

    def _predict_mean(self, X: Windows) -> np.ndarray:
        outputs = []
        with torch_threads(self.threads), torch.inference_mode():
            for chunk in iter_windows(X):
                # Copied into torch's own (64-byte aligned) memory: on AVX2 the GEMM's last bits
                # depend on where its operand starts, and a window may start anywhere in a walk.
                x = torch.empty(chunk.shape, dtype=torch.float32).copy_(
                    torch.from_numpy(np.ascontiguousarray(chunk, dtype=np.float32))
                )
                out = self.module_(x)
                outputs.append((out[:, -1, :] if out.ndim == 3 else out).numpy())
        return np.concatenate(outputs).astype(np.float64) if outputs else np.zeros((0, self._shape().n_targets))

    def _save_state(self, folder: Path) -> dict[str, Any]:
        # Plain arrays in an npz (never a pickle): the state_dict's tensors, by their names.
        save_arrays(folder / WEIGHTS, **{k: v.detach().cpu().numpy() for k, v in self.module_.state_dict().items()})
        return {
            "shape": list(self._shape()),  # what the module is built from when it loads
            "history": self.history_,
            "device": getattr(self, "device_", "cpu"),  # where it was trained, and in what arithmetic
            "precision": getattr(self, "precision_", "float32"),
        }

    def _load_state(self, folder: Path, state: dict[str, Any]) -> None:
        shape = state.get("shape")
        if not (isinstance(shape, list) and len(shape) == 3 and all(isinstance(n, int) and n >= 1 for n in shape)):
            raise ValueError(f"estimator.json: state.shape must be three positive whole numbers, got {shape!r}")
        self.input_shape_ = InputShape(*shape)
        self.history_ = state.get("history", {})
        self.best_val_loss_ = self.history_.get("best_val_loss")
        self.module_ = self._build(*self.input_shape_)
        self.module_.load_state_dict(_weights(folder), strict=True)
        self.module_.eval()
        self.device_ = state.get("device", "cpu")  # where and in what it was trained
        self.precision_ = state.get("precision", "float32")


WEIGHTS = "weights.npz"
LEGACY_WEIGHTS = "weights.pt"  # runs saved before weights were npz: a torch pickle container


def _weights(folder: Path) -> dict[str, torch.Tensor]:
    """The saved state_dict: from the npz (no unpickling at all), or from an older run's ``weights.pt``
    read with ``weights_only=True`` (torch's restricted unpickler, which refuses any other object)."""
    if (folder / WEIGHTS).is_file():
        return {k: torch.from_numpy(v) for k, v in load_arrays(folder / WEIGHTS).items()}
    if (folder / LEGACY_WEIGHTS).is_file():
        return torch.load(folder / LEGACY_WEIGHTS, weights_only=True, map_location="cpu")
    raise FileNotFoundError(f"no {WEIGHTS} in {folder}")
