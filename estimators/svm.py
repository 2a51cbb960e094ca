"""Support-vector regression (RBF), one model per target, on features of the whole window.

Two window representations are tried: the flattened window (window x features values) and
summary statistics of each feature over the window (mean, std, min, max, last value). On a small
subsample both are fitted and scored on validation windows; the better one is then fitted on the
full training subsample. SVR's fit cost grows as n^2, so training uses at most ``max_train``
windows evenly spaced over the training walks (the flattened window, with many times the summary's
values a window, costs several times as much to fit).

Prediction evaluates the RBF expansion from the stored support vectors with numpy, so a saved
model is plain arrays (npz) and loads without pickle.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .base import PointEstimator, Progress, load_arrays, save_arrays
from .params import at_least, in_range, positive
from .windows import Windows, WindowSet, iter_windows

REPRESENTATIONS = ("auto", "flat", "summary")
#: The smallest spread a representation's column is divided by, in the z-scored features' unit (a
#: tenth of a training sigma). Some summary columns barely move in training (a foot sensor's minimum
#: over a window is zero in all but a few windows: a spread of ~1e-5 on the paper dataset); scaled to
#: unit spread, a sensor error of 2 % of the feature's sigma would move them by thousands and leave
#: every test window far from every support vector, so the RBF expansion would give its intercept
#: alone. A column constant in training (spread below ``CONSTANT``) carries nothing the model learnt
#: from and gets weight zero, so what a sensor reads there at test time cannot move the estimate.
MIN_SCALE = 0.1
CONSTANT = 1e-8


def window_features(windows: np.ndarray, representation: str) -> np.ndarray:
    """(n, window, f) -> (n, window * f) for ``flat``, (n, 5 f) for ``summary``."""
    if representation == "flat":
        return windows.reshape(len(windows), -1)
    return np.concatenate(
        [windows.mean(axis=1), windows.std(axis=1), windows.min(axis=1), windows.max(axis=1), windows[:, -1]], axis=1
    )


class SVM(PointEstimator):
    name = "svm"
    param_checks = {
        "C": (positive, "> 0"),
        "epsilon": (at_least(0), ">= 0"),
        "gamma": (lambda g: g in ("scale", "auto") if isinstance(g, str) else g > 0, "'scale', 'auto' or > 0"),
        "representation": (lambda r: r in REPRESENTATIONS, f"one of {', '.join(REPRESENTATIONS)}"),
        # SVR's fit cost grows as n^2: a million windows would not finish.
        "max_train": (in_range(2, 200_000), "in [2, 200000]"),
        "select_train": (in_range(2, 200_000), "in [2, 200000]"),
        "select_val": (in_range(1, 1_000_000), "in [1, 1000000]"),
    }

    def __init__(
        self,
        *,
        C: float = 1.0,
        epsilon: float = 0.05,
        gamma: str | float = "scale",
        representation: str = "auto",
        max_train: int = 8000,
        select_train: int = 2000,
        select_val: int = 1000,
        seed: int = 0,
    ):
        self.C = C
        self.epsilon = epsilon
        self.gamma = gamma
        self.representation = representation
        self.max_train = max_train
        self.select_train = select_train
        self.select_val = select_val
        self.seed = seed

    @classmethod
    def test_params(cls) -> dict[str, Any]:
        return {"max_train": 150, "select_train": 80, "select_val": 60}

    @classmethod
    def quick_params(cls) -> dict[str, Any]:
        return {"max_train": 1500, "select_train": 500, "select_val": 300}

    def skip(self, spec: Any) -> tuple[bool, str | None]:
        if self.representation not in REPRESENTATIONS:
            return True, f"representation must be one of {', '.join(REPRESENTATIONS)}"
        return False, None

    def _fit_targets(self, x: np.ndarray, y: np.ndarray) -> list[Any]:
        from sklearn.svm import SVR

        models = []
        for k in range(y.shape[1]):
            model = SVR(kernel="rbf", C=self.C, epsilon=self.epsilon, gamma=self.gamma)
            model.fit(x, y[:, k])
            models.append(model)
        return models

    def _score(self, train: WindowSet, val: WindowSet, representation: str) -> float:
        sub = train.evenly_spaced(self.select_train)
        x, mean, std = self._standardised(window_features(np.asarray(sub.X, dtype=np.float64), representation))
        models = self._fit_targets(x, sub.y)
        check = val.evenly_spaced(self.select_val)
        xv = (window_features(np.asarray(check.X, dtype=np.float64), representation) - mean) / std
        prediction = np.column_stack([m.predict(xv) for m in models])
        return float(((prediction - check.y) ** 2).mean(axis=0).sum())

    @staticmethod
    def _standardised(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        std = np.where(std < CONSTANT, np.inf, np.maximum(std, MIN_SCALE))  # x / inf: weight zero
        return (x - mean) / std, mean, std

    def fit(self, train: WindowSet, val: WindowSet, *, progress: Progress = False) -> SVM:
        if self.representation == "auto":
            self.selection_ = {rep: self._score(train, val, rep) for rep in ("flat", "summary")}
            self.representation_ = min(self.selection_, key=self.selection_.__getitem__)
        else:
            self.selection_ = {}
            self.representation_ = self.representation
        sub = train.evenly_spaced(self.max_train)
        features = window_features(np.asarray(sub.X, dtype=np.float64), self.representation_)
        x, self.x_mean_, self.x_std_ = self._standardised(features)
        models = self._fit_targets(x, sub.y)
        self.support_ = [m.support_vectors_.astype(np.float64) for m in models]
        self.dual_coef_ = [m.dual_coef_.ravel().astype(np.float64) for m in models]
        self.intercept_ = np.array([float(m.intercept_[0]) for m in models])
        self.gamma_ = np.array([float(m._gamma) for m in models])
        self.n_train_: int | None = len(sub)
        self.fitted_ = True
        self._calibrate(val)
        return self

    def _predict_mean(self, X: Windows) -> np.ndarray:
        outputs = []
        for chunk in iter_windows(X, size=1024):
            x = (window_features(chunk.astype(np.float64), self.representation_) - self.x_mean_) / self.x_std_
            columns = []
            for sv, coef, b, gamma in zip(self.support_, self.dual_coef_, self.intercept_, self.gamma_):
                sq = (x * x).sum(1)[:, None] + (sv * sv).sum(1)[None, :] - 2.0 * x @ sv.T
                columns.append(np.exp(-gamma * np.maximum(sq, 0.0)) @ coef + b)
            outputs.append(np.column_stack(columns))
        return np.concatenate(outputs) if outputs else np.zeros((0, len(self.intercept_)))

    def _save_state(self, folder: Path) -> dict[str, Any]:
        arrays = {"x_mean": self.x_mean_, "x_std": self.x_std_, "intercept": self.intercept_, "gamma": self.gamma_}
        for k, (sv, coef) in enumerate(zip(self.support_, self.dual_coef_)):
            arrays[f"support_{k}"] = sv
            arrays[f"dual_coef_{k}"] = coef
        save_arrays(folder / "state.npz", **arrays)
        return {
            "representation": self.representation_,
            "selection": self.selection_,
            "n_train": self.n_train_,
            "n_targets": len(self.support_),
        }

    def _load_state(self, folder: Path, state: dict[str, Any]) -> None:
        arrays = load_arrays(folder / "state.npz")
        self.representation_ = state["representation"]
        self.selection_ = state.get("selection", {})
        self.n_train_ = state.get("n_train")
        self.x_mean_, self.x_std_ = arrays["x_mean"], arrays["x_std"]
        self.intercept_, self.gamma_ = arrays["intercept"], arrays["gamma"]
        self.support_ = [arrays[f"support_{k}"] for k in range(state["n_targets"])]
        self.dual_coef_ = [arrays[f"dual_coef_{k}"] for k in range(state["n_targets"])]
