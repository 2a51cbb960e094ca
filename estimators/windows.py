"""Window sets: what ``fit`` receives. Overlapping windows as views into whole walks.

The paper train split holds about 540,000 samples; every overlapping 30-sample window at once
would be ~3 GB. So a ``WindowSet`` keeps the walks' samples once, contiguous, and a window is just
the index of its last sample: ``X[i]`` gathers ``(window, n_features)`` on demand. No window
crosses two walks. Features and targets are already selected and z-scored by the harness.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .dataset_info import DatasetInfo


class WindowView:
    """Lazily indexable ``(n, window, width)`` windows over one sample array."""

    def __init__(self, samples: np.ndarray, ends: np.ndarray, window: int):
        self._samples = samples
        self._ends = ends
        self._offsets = np.arange(-window + 1, 1)
        self.window = window

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self._ends), self.window, self._samples.shape[1])

    @property
    def dtype(self) -> np.dtype:
        return self._samples.dtype

    def __len__(self) -> int:
        return len(self._ends)

    def __getitem__(self, index: Any) -> np.ndarray:
        """``view[i]`` is ``(window, width)``; ``view[array]`` or ``view[slice]`` is ``(k, window, width)``."""
        ends = self._ends[index]
        if np.ndim(ends) == 0:
            return self._samples[ends + self._offsets]
        return self._samples[ends[:, None] + self._offsets]

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> np.ndarray:
        out = self[np.arange(len(self))]
        return out.astype(dtype) if dtype is not None else out

    def batches(self, size: int = 4096) -> Iterator[np.ndarray]:
        """Consecutive ``(k, window, width)`` chunks, for predicting over a large set."""
        for start in range(0, len(self), size):
            yield self[slice(start, start + size)]


#: What ``predict`` takes: a ``WindowView``, an ``(n, window, f)`` array or one ``(window, f)`` window.
Windows = WindowView | np.ndarray


@dataclass
class WindowSet:
    """Every window of ``window`` samples that fits inside one walk, over one split.

    ``features`` (N, F) and ``targets`` (N, T) are the split's samples, walk after walk;
    ``walk_starts`` (W + 1,) the offset of each walk and the total; ``ends`` (n,) the last sample of
    each window (all valid ones unless a subset was taken). ``schema`` lists the selected features
    (``name``, ``group``, ``unit``), ``target_names`` the targets. ``feature_mean`` / ``feature_std``
    and ``target_mean`` / ``target_std`` are the training statistics used for the z-scoring (an
    estimator with a physical model, the EKF, undoes it with them). ``manifest`` is the dataset's;
    ``info`` its physical constants, typed (``DatasetInfo``: what a physical model reads, built once by
    the harness from the manifest; ``None`` for a set made without one). ``meta`` holds per-sample
    arrays the harness uses (``boundary_dist``, ``episode``, ...).
    """

    features: np.ndarray
    targets: np.ndarray
    walk_starts: np.ndarray
    window: int
    schema: list[dict[str, Any]]
    target_names: list[str]
    feature_mean: np.ndarray
    feature_std: np.ndarray
    target_mean: np.ndarray
    target_std: np.ndarray
    manifest: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, np.ndarray] = field(default_factory=dict)
    ends: np.ndarray = None  # type: ignore[assignment]  # None: every valid window (set in __post_init__)
    info: DatasetInfo | None = None

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ValueError(f"window must be at least 1, got {self.window}")
        self.features = np.ascontiguousarray(self.features, dtype=np.float32)
        self.targets = np.ascontiguousarray(self.targets, dtype=np.float32)
        if self.ends is None:
            self.ends = valid_ends(self.walk_starts, self.window)

    # -- what estimators read -----------------------------------------------------------------
    @property
    def X(self) -> WindowView:
        """Windows of features, ``(n, window, n_features)``."""
        return WindowView(self.features, self.ends, self.window)

    @property
    def y_seq(self) -> WindowView:
        """Targets at every step of each window, ``(n, window, n_targets)``."""
        return WindowView(self.targets, self.ends, self.window)

    @property
    def y(self) -> np.ndarray:
        """Targets at each window's last step, ``(n, n_targets)``."""
        return self.targets[self.ends]

    @property
    def n_features(self) -> int:
        return self.features.shape[1]

    @property
    def n_targets(self) -> int:
        return self.targets.shape[1]

    @property
    def feature_names(self) -> list[str]:
        return [f["name"] for f in self.schema]

    def __len__(self) -> int:
        return len(self.ends)

    def __repr__(self) -> str:
        # One line: the dataclass's default would print every array and the whole manifest.
        return (
            f"WindowSet({len(self)} windows of {self.window} samples, {self.n_features} features, "
            f"targets {', '.join(self.target_names)}, {len(self.walk_starts) - 1} walks)"
        )

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """Indices of ``size`` windows drawn uniformly (so walks weigh by their length)."""
        return rng.integers(0, len(self.ends), size=size)

    def subset(self, index: Any) -> WindowSet:
        """The same walks with only some windows (index into ``range(len(self))``)."""
        return dataclasses.replace(self, ends=self.ends[np.asarray(index)])

    def evenly_spaced(self, n: int) -> WindowSet:
        """``n`` windows evenly spaced over the set (all of them if there are fewer)."""
        if n >= len(self):
            return self
        return self.subset(np.unique(np.linspace(0, len(self) - 1, n).round().astype(np.int64)))

    def with_window(self, window: int) -> WindowSet:
        """The same samples cut into windows of another length."""
        return dataclasses.replace(self, window=window, ends=None)  # type: ignore[arg-type]  # recomputed

    def walk_of(self) -> np.ndarray:
        """Which walk (0-based, in this set) each window's last sample belongs to, ``(n,)``."""
        return np.searchsorted(self.walk_starts, self.ends, side="right") - 1


def valid_ends(walk_starts: np.ndarray, window: int) -> np.ndarray:
    """Last-sample indices of every window that lies inside one walk."""
    parts = [
        np.arange(start + window - 1, stop, dtype=np.int64)
        for start, stop in zip(walk_starts[:-1], walk_starts[1:])
        if stop - start >= window
    ]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def as_array(X: Windows) -> np.ndarray:
    """Windows as a float32 ndarray ``(n, window, f)``, from a ``WindowView`` or any array-like."""
    if isinstance(X, WindowView):
        return X[np.arange(len(X))]
    array = np.asarray(X, dtype=np.float32)
    if array.ndim == 2:  # a single window
        array = array[None]
    if array.ndim != 3:
        raise ValueError(f"X must be windows of shape (n, window, n_features), got shape {array.shape}")
    return array


def n_windows(X: Windows) -> int:
    """How many windows ``X`` holds (a single ``(window, f)`` array counts as one)."""
    if isinstance(X, WindowView):
        return len(X)
    shape = np.shape(X)
    return 1 if len(shape) == 2 else shape[0]


def iter_windows(X: Windows, size: int = 4096) -> Iterator[np.ndarray]:
    """Chunks of ``(k, window, f)`` float32 arrays from a ``WindowView`` or an array."""
    if isinstance(X, WindowView):
        yield from X.batches(size)
        return
    array = as_array(X)
    for start in range(0, len(array), size):
        yield array[start : start + size]
