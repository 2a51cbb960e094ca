"""The mean-label baseline: predicts the training mean of every target, whatever it sees.

On z-scored labels its error sigma is about 1 per target and its validation loss, summed over two
targets, about 2 (the thesis's reference, 1.892, was in its own units).
"""

from __future__ import annotations

import numpy as np

from .base import BaseEstimator, load_arrays, save_arrays
from .windows import n_windows


class Mean(BaseEstimator):
    name = "mean"
    ignores = ("width", "window", "features")

    def __init__(self, *, seed: int = 0):
        self.seed = seed

    def fit(self, train, val=None) -> Mean:
        self.mean_ = train.targets.mean(axis=0).astype(np.float64)
        self.std_ = train.targets.std(axis=0).astype(np.float64)
        self.fitted_ = True
        return self

    def predict(self, X, return_std: bool = False):
        self._check_fitted()
        n = n_windows(X)
        mean = np.tile(self.mean_, (n, 1))
        if return_std:
            return mean, np.tile(self.std_, (n, 1))
        return mean

    def _save_state(self, folder):
        save_arrays(folder / "state.npz", mean=self.mean_, std=self.std_)
        return {}

    def _load_state(self, folder, state):
        arrays = load_arrays(folder / "state.npz")
        self.mean_, self.std_ = arrays["mean"], arrays["std"]
