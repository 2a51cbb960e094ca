"""MiniRocket random-convolution features with a ridge regression: the strong, fast baseline of
time-series extrinsic regression.

The window (``window`` samples of every feature, a multivariate series) is transformed by
MiniRocket (Dempster, Schmidt and Webb, 2021) as sktime implements it: 84 fixed kernels of length
9 at a few dilations, each applied to a random subset of the channels, with biases drawn from the
convolution outputs of training windows; each feature is the proportion of positive values (PPV).
The features are standardised and a ridge regression per target is fitted on them, its penalty
chosen on validation windows (``walkbench.estimators.ridge``), as the MiniRocket regressors of sktime and
aeon do with ``RidgeCV``. ``RidgeCV``'s leave-one-out works on an ``n x n`` problem whose cost grows
as the cube of the windows (130 s at 8,000 windows here, with the test σ still falling); the
normal equations accumulated in chunks cost ``n p^2`` and take ``max_train`` windows evenly spaced
over the training walks (at window 30 on the paper data the test σ fell from 0.308 / 0.299 at
4,000 windows to 0.281 / 0.278 at 16,000 and 0.264 / 0.255 at 50,000;
``benchmarks/perf/rocket_subsample.py`` prints it). MiniRocket's kernels have 9 taps: windows
shorter than 9 samples are declined.

The learned state is plain arrays (npz): the transform's parameters (channels per combination,
channel indices, dilations, features per dilation, biases) and the ridge's weights with the
standardisation folded in. Prediction calls sktime's numba kernel with those parameters.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .base import PointEstimator, Progress, load_arrays, save_arrays, spec_value
from .params import in_range
from .ridge import fit_ridge
from .windows import Windows, WindowSet, iter_windows

#: MiniRocket's kernel length: the shortest series it transforms.
MIN_WINDOW = 9
#: Windows transformed at a time (a chunk's features: about 160 MB at 10,000 features).
CHUNK = 4096
#: The transform's parameter arrays, in the order sktime's kernel takes them, and their dtypes.
PARAMETERS = (
    ("channels_per_combination", np.int32),
    ("channel_indices", np.int32),
    ("dilations", np.int32),
    ("features_per_dilation", np.int32),
    ("biases", np.float32),
)


def _kernels():
    """sktime's MiniRocket (multivariate) functions, where this version keeps them: ``fit(X, num_features,
    max_dilations_per_kernel, seed) -> parameters`` and ``transform(X, parameters) -> features``."""
    try:
        from sktime.transformations.rocket import _minirocket_multi_numba as kernels
    except ImportError:  # sktime before 1.3 kept the rocket transforms under transformations.panel
        from sktime.transformations.panel.rocket import _minirocket_multi_numba as kernels
    return kernels._fit_multi, kernels._transform_multi


@contextlib.contextmanager
def _numba_threads(threads: int | None) -> Iterator[None]:
    """Run the block with numba's parallel kernels on ``threads`` threads (``None``: as set)."""
    if threads is None:
        yield
        return
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _series(windows: Windows) -> np.ndarray:
    """(n, window, features) -> (n, features, window) float32: the layout MiniRocket takes."""
    return np.ascontiguousarray(np.asarray(windows, dtype=np.float32).transpose(0, 2, 1))


class Rocket(PointEstimator):
    """MiniRocket features -> standardised -> a ridge regression per target."""

    name = "rocket"
    param_checks = {
        "num_kernels": (in_range(84, 100_000), "in [84, 100000]"),
        "max_dilations": (in_range(1, 1024), "in [1, 1024]"),
        "max_train": (in_range(10, 10_000_000), "in [10, 10000000]"),
        "val_windows": (in_range(10, 1_000_000), "in [10, 1000000]"),
        "threads": (in_range(1, 1024), "in [1, 1024]"),
    }

    def __init__(
        self,
        *,
        num_kernels: int = 10_000,
        max_dilations: int = 32,
        max_train: int = 150_000,
        val_windows: int = 4000,
        seed: int = 0,
        threads: int | None = None,
    ):
        self.num_kernels = num_kernels  # features, rounded down to a multiple of 84 by MiniRocket
        self.max_dilations = max_dilations  # dilations per kernel at most
        self.max_train = max_train  # training windows the ridge is fitted on
        self.val_windows = val_windows  # validation windows its penalty is chosen on
        self.seed = seed
        self.threads = threads  # numba and BLAS threads while fitting and predicting; None: as set

    @classmethod
    def test_params(cls) -> dict[str, Any]:
        return {"num_kernels": 168, "max_train": 120, "val_windows": 60}

    @classmethod
    def quick_params(cls) -> dict[str, Any]:
        return {"num_kernels": 2016, "max_train": 5000, "val_windows": 1000}

    def skip(self, spec: Any) -> tuple[bool, str | None]:
        window = spec_value(spec, "window")
        if window is not None and window < MIN_WINDOW:
            return True, f"MiniRocket's kernels have {MIN_WINDOW} taps; window {window} is shorter"
        return False, None

    @contextlib.contextmanager
    def _limits(self) -> Iterator[None]:
        """numba's and BLAS's threads at ``threads`` for the block (``None``: as they are)."""
        from threadpoolctl import threadpool_limits

        with _numba_threads(self.threads), threadpool_limits(self.threads):
            yield

    def fit(self, train: WindowSet, val: WindowSet, *, progress: Progress = False) -> Rocket:
        if train.window < MIN_WINDOW:
            raise ValueError(f"MiniRocket needs windows of at least {MIN_WINDOW} samples, got {train.window}")
        fit_parameters, _ = _kernels()
        sub = train.evenly_spaced(self.max_train)
        check = val.evenly_spaced(self.val_windows)
        with self._limits():
            # The biases come from the convolutions of training windows (a random one per kernel and
            # dilation). sktime seeds numpy's global generator: keep the caller's state as it was.
            state = np.random.get_state()
            try:
                biases_from = _series(sub.evenly_spaced(CHUNK).X)
                parameters = fit_parameters(biases_from, self.num_kernels, self.max_dilations, self.seed)
            finally:
                np.random.set_state(state)
            self.parameters_ = tuple(np.asarray(a, dtype=dtype) for a, (_, dtype) in zip(parameters, PARAMETERS))
            chunks = (
                (self._features(sub.X[start : start + CHUNK]), sub.y[start : start + CHUNK])
                for start in range(0, len(sub), CHUNK)
            )
            ridge = fit_ridge(chunks, self._features(check.X), check.y)
        self.coef_, self.intercept_, self.alpha_ = ridge.coef, ridge.intercept, ridge.alpha
        self.n_train_: int | None = len(sub)
        self.fitted_ = True
        self._calibrate(val)
        return self

    def _features(self, windows: Windows) -> np.ndarray:
        """(k, window, features) windows -> (k, MiniRocket features), float64."""
        return self._transform(_series(np.asarray(windows))).astype(np.float64)

    def _transform(self, series: np.ndarray) -> np.ndarray:
        _, transform = _kernels()
        return transform(series, self.parameters_)

    @property
    def n_features_(self) -> int:
        """MiniRocket features the ridge reads."""
        return int(self.coef_.shape[1])

    def _predict_mean(self, X: Windows) -> np.ndarray:
        outputs = []
        with self._limits():
            for chunk in iter_windows(X, size=CHUNK):
                outputs.append(self._features(chunk) @ self.coef_.T + self.intercept_)
        return np.concatenate(outputs) if outputs else np.zeros((0, len(self.intercept_)))

    def _save_state(self, folder: Path) -> dict[str, Any]:
        arrays = {name: a for (name, _), a in zip(PARAMETERS, self.parameters_)}
        save_arrays(folder / "state.npz", coef=self.coef_, intercept=self.intercept_, alpha=self.alpha_, **arrays)
        return {"n_train": self.n_train_, "n_features": self.n_features_}

    def _load_state(self, folder: Path, state: dict[str, Any]) -> None:
        arrays = load_arrays(folder / "state.npz")
        self.parameters_ = tuple(np.ascontiguousarray(arrays[name], dtype=dtype) for name, dtype in PARAMETERS)
        self.coef_ = arrays["coef"]
        self.intercept_ = arrays["intercept"]
        self.alpha_ = arrays["alpha"]
        self.n_train_ = state.get("n_train")
        if self.coef_.ndim != 2 or self.coef_.shape[1] != len(self.parameters_[4]):
            raise ValueError("state.npz: the ridge's weights do not match the transform's features")
