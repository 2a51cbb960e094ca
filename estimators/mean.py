"""The mean-label baseline: predicts the training mean of every target, whatever it sees.

On z-scored labels its error sigma is about 1 per target and its validation loss, summed over two
targets, about 2 (the thesis's reference, 1.892, was in its own units).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .base import BaseEstimator, Progress, load_arrays, save_arrays
from .windows import Windows, WindowSet, n_windows


class Mean(BaseEstimator):
    name = "mean"
    ignores = ("window", "features")  # it reads no window; width, epochs, patience: it has no such parameter

    def __init__(self, *, seed: int = 0):
        self.seed = seed

    def fit(self, train: WindowSet, val: WindowSet | None = None, *, progress: Progress = False) -> Mean:
        self.mean_ = train.targets.mean(axis=0).astype(np.float64)
        self.std_ = train.targets.std(axis=0).astype(np.float64)
        self.fitted_ = True
        return self

    def predict(self, X: Windows, return_std: bool = False) -> Any:
        self._check_fitted()
        n = n_windows(X)
        mean = np.tile(self.mean_, (n, 1))
        if return_std:
            return mean, np.tile(self.std_, (n, 1))
        return mean

    def _save_state(self, folder: Path) -> dict[str, Any]:
        save_arrays(folder / "state.npz", mean=self.mean_, std=self.std_)
        return {}

    def _load_state(self, folder: Path, state: dict[str, Any]) -> None:
        arrays = load_arrays(folder / "state.npz")
        self.mean_, self.std_ = arrays["mean"], arrays["std"]
