"""An example third-party estimator for walkbench: ridge regression on window summary features.

Install it (``pip install ./examples/plugin``) and it appears in ``bench list``, passes
``bench check-estimator ridge`` and runs with ``bench run --estimator ridge`` -- no change to
walkbench itself.
"""

from __future__ import annotations

import numpy as np

from walkbench.estimators.base import BaseEstimator, load_arrays, save_arrays
from walkbench.estimators.windows import iter_windows


def _summary(windows: np.ndarray) -> np.ndarray:
    """(n, window, f) -> (n, 3 f + 1): mean, std and last value of each feature, and a bias."""
    n = len(windows)
    return np.concatenate([windows.mean(1), windows.std(1), windows[:, -1], np.ones((n, 1))], axis=1)


class Ridge(BaseEstimator):
    """Ridge regression of the last step's targets on the window's summary features.

    It has no ``width``, ``epochs`` or ``patience`` parameter, so those run flags are recorded as
    not applicable; it reads every window and feature group, so it ignores nothing."""

    name = "ridge"

    def __init__(self, *, alpha: float = 1.0, max_train: int = 20000, seed: int = 0):
        self.alpha = alpha
        self.max_train = max_train
        self.seed = seed

    @classmethod
    def test_params(cls):
        return {"max_train": 200}

    def fit(self, train, val, *, progress=False):
        rng = np.random.default_rng(self.seed)
        index = rng.choice(len(train), size=min(self.max_train, len(train)), replace=False)
        x = _summary(np.asarray(train.X[np.sort(index)], dtype=np.float64))
        y = train.y[np.sort(index)].astype(np.float64)
        self.coef_ = np.linalg.solve(x.T @ x + self.alpha * np.eye(x.shape[1]), x.T @ y)
        self.fitted_ = True
        return self

    def predict(self, X, return_std=False):
        self._check_fitted()
        if return_std:
            raise NotImplementedError("ridge has no predictive sigma")
        return np.concatenate([_summary(c.astype(np.float64)) @ self.coef_ for c in iter_windows(X)])

    def _save_state(self, folder):
        save_arrays(folder / "state.npz", coef=self.coef_)
        return {}

    def _load_state(self, folder, state):
        self.coef_ = load_arrays(folder / "state.npz")["coef"]
