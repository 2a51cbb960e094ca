"""A predictive sigma that widens when the sensors read what no training walk showed.

The calibrated sigma (``walkbench.estimators.uncertainty``) depends only on the prediction: fitted on
in-distribution validation walks, it stays as narrow as there when a force sensor dies, and a user
is told the estimate is good when it is worthless. This module adds an **input-novelty** term:

1. **How unusual each sensor group reads.** A window's summary is each feature's mean over the
   window and the log of its spread, ``log(std + SUMMARY_EPS)`` (a dead sensor reads constant: its
   spread collapses; a noisy one spreads). Each is standardised by its mean and standard deviation
   over training windows, the standard deviation floored (``MEAN_FLOOR``, ``LOG_STD_FLOOR``) so that
   a feature that barely moves in training (a body's distance) does not call small noise a fault.
   A group's novelty ``d_g`` is the root mean square of its standardised summaries; the groups are
   the sensors ``walkbench.estimators.augment.sensor_groups`` names (each body's state, each foot's
   forces, the right foot's in heel and toe halves).
2. **Only what exceeds in-distribution.** ``h_g = log(1 + max(0, d_g - q_g))``, ``q_g`` the
   ``1 - UNTOUCHED / G`` quantile of ``d_g`` over the validation windows (``G`` groups): every term
   is zero on all but about ``UNTOUCHED`` (1 %) of in-distribution windows.
3. **A variance per group.** ``sigma'^2 = sigma^2 + sum_g v_g h_g`` per target, ``v_g >= 0``: faults
   of separate sensors add variance, as independent errors do. ``v`` minimises the Gaussian negative
   log-likelihood of the model's errors on the validation windows as they are together with a copy in
   which each window has one fault: one sensor group dead (reading zero in its physical unit), or
   noisy (``NOISE_RANGE`` of its training sigma), or drifted (gain and bias ``DRIFT``), and a copy in
   which each window has two such faults, on two groups. A group whose fault the model shrugs off
   gets ``v_g`` at or near 0. The second copy is there because a network trained with sensor
   augmentation has seen each group's fault alone: its errors under one fault teach a widening too
   narrow for a fault it was not trained on, and two faults at once, rare in training, stand in for
   one. The right foot's forces are never dead whole in either copy (one half at a time, never both
   in one window), so the robustness suite's dead right foot stays a test of what was not shown.

Everything is fitted on training windows (the summaries' scale) and validation windows (the
thresholds and variances), never on test windows. Off by default (``sigma_novelty``): the sigma
then is the calibrated one, to the bit.

Streaming: a mode that updates one sample at a time keeps the last ``window`` samples and widens
its sigma the same way once it holds a full window (before that, the calibrated sigma alone); the
``exact`` mode predicts whole windows and so widens as ``predict`` does.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .augment import drifted, fault_values, sensor_groups
from .windows import Windows, WindowSet, iter_windows

#: Added to a feature's spread over a window before its log: a dead sensor's zero spread stays finite.
SUMMARY_EPS = 0.05
#: Floors of the training standard deviation of a window's mean (z units) and of its log spread.
MEAN_FLOOR = 0.1
LOG_STD_FLOOR = 0.25
#: About the share of in-distribution (validation) windows whose sigma is widened at all.
UNTOUCHED = 0.01
#: Training windows (evenly spaced, at most) the summaries' scale is taken from.
REFERENCE_WINDOWS = 20_000
#: Validation windows (evenly spaced, at most) the thresholds and variances are fitted on.
FIT_WINDOWS = 8000
#: The faults of the fitting copy: the noise's sigma drawn in this range (fractions of training sigma),
#: the drift's gain and bias sigma.
NOISE_RANGE = (0.02, 0.3)
DRIFT = 0.1

#: ``predict(X) -> (mean, calibrated sigma)``, both ``(n, T)``: the estimator before widening.
PredictWithSigma = Callable[[Windows], tuple[np.ndarray, np.ndarray]]


def window_summary(X: Windows) -> np.ndarray:
    """``(n, 2F)``: each feature's mean over each window, then the log of its spread; in chunks of
    windows, so that a large set costs no more memory than a chunk."""
    parts = []
    for chunk in iter_windows(X):
        chunk = np.asarray(chunk, dtype=np.float64)
        parts.append(np.concatenate([chunk.mean(axis=1), np.log(chunk.std(axis=1) + SUMMARY_EPS)], axis=1))
    return np.concatenate(parts) if parts else np.zeros((0, 2 * np.shape(X)[-1]))


def summary_of_moments(mean: np.ndarray, mean_square: np.ndarray) -> np.ndarray:
    """``(2F,)``: ``window_summary`` of one window from its features' mean and mean square (what a
    streamer keeps as running sums)."""
    spread = np.sqrt(np.maximum(mean_square - mean * mean, 0.0))
    return np.concatenate([mean, np.log(spread + SUMMARY_EPS)])


#: A streamer's running sums are summed afresh from its samples every this many windows (the
#: additions and subtractions of a long stream would otherwise drift).
RESUM_WINDOWS = 64


class RunningSummary:
    """``window_summary`` of a stream's last ``window`` samples, kept as running sums of each feature
    and its square: a few array operations a sample, however long the window."""

    def __init__(self, window: int, n_features: int):
        self.window = window
        self._ring = np.zeros((window, n_features))
        self._sum = np.zeros(n_features)
        self._square = np.zeros(n_features)
        self.count = 0

    def reset(self) -> None:
        self.count = 0
        self._sum[:] = 0.0
        self._square[:] = 0.0

    def push(self, sample: np.ndarray) -> None:
        x = np.asarray(sample, dtype=np.float64)
        slot = self.count % self.window
        if self.count >= self.window:
            old = self._ring[slot]
            self._sum -= old
            self._square -= old * old
        self._ring[slot] = x
        self._sum += x
        self._square += x * x
        self.count += 1
        if self.count % (RESUM_WINDOWS * self.window) == 0:
            self._sum = self._ring.sum(axis=0)
            self._square = (self._ring * self._ring).sum(axis=0)

    @property
    def full(self) -> bool:
        return self.count >= self.window

    def summary(self) -> np.ndarray:
        """The last ``window`` samples' summary ``(2F,)`` (meaningful once ``full``)."""
        return summary_of_moments(self._sum / self.window, self._square / self.window)


@dataclass(frozen=True, eq=False)
class NoveltyModel:
    """The widening of one fitted estimator's sigma; arrays as described in the module."""

    group_of: np.ndarray  # (F,): each feature's sensor group, 0..G-1
    loc: np.ndarray  # (2F,): the summaries' training mean
    scale: np.ndarray  # (2F,): their floored training standard deviation
    threshold: np.ndarray  # (G,): q_g
    variance: np.ndarray  # (T, G): v_g per target (normalised units squared)
    n_windows: int  # fitting windows, clean and faulty together

    @property
    def n_groups(self) -> int:
        return len(self.threshold)

    @functools.cached_property
    def _averaging(self) -> np.ndarray:
        """``(2F, G)``: the mean over each group's summaries, as a matrix (one product a window)."""
        both = np.concatenate([self.group_of, self.group_of])
        onehot = (both[:, None] == np.arange(self.n_groups)[None, :]).astype(np.float64)
        return onehot / onehot.sum(axis=0)

    def distances(self, X: Windows) -> np.ndarray:
        """``(n, G)``: each window's novelty ``d_g`` per sensor group."""
        return self._distances(window_summary(X))

    def _distances(self, summary: np.ndarray) -> np.ndarray:
        z = (summary - self.loc) / self.scale
        return np.sqrt((z * z) @ self._averaging)

    def terms(self, X: Windows) -> np.ndarray:
        """``(n, G)``: each window's ``h_g``, zero where the group reads as in distribution."""
        return self._terms(window_summary(X))

    def _terms(self, summary: np.ndarray) -> np.ndarray:
        return np.log1p(np.maximum(0.0, self._distances(summary) - self.threshold))

    def widen(self, sigma: np.ndarray, X: Windows) -> np.ndarray:
        """The calibrated ``sigma`` ``(n, T)`` of the windows ``X``, widened by their novelty."""
        sigma = np.asarray(sigma, dtype=np.float64)
        extra = self.terms(X) @ self.variance.T
        if extra.shape != sigma.shape:
            raise ValueError(f"sigma of shape {sigma.shape} for {len(extra)} window(s) of {self.n_targets} target(s)")
        return np.sqrt(sigma**2 + extra)

    def widen_one(self, sigma: np.ndarray, summary: np.ndarray) -> np.ndarray:
        """The calibrated ``sigma`` ``(T,)`` of one window whose ``window_summary`` is ``summary`` ``(2F,)``,
        widened (a streamer's update: a few small products)."""
        extra = self.variance @ self._terms(summary)
        return np.sqrt(np.asarray(sigma, dtype=np.float64) ** 2 + extra)

    @property
    def n_targets(self) -> int:
        return len(self.variance)

    def to_document(self) -> dict[str, Any]:
        """A JSON-able table (``estimator.json``'s ``novelty``)."""
        arrays = ("group_of", "loc", "scale", "threshold", "variance")
        return {**{k: np.asarray(getattr(self, k)).tolist() for k in arrays}, "n_windows": self.n_windows}

    @classmethod
    def from_document(cls, doc: Mapping[str, Any], n_features: int, n_targets: int) -> NoveltyModel:
        """The model ``to_document`` wrote, for an estimator of ``n_features`` and ``n_targets``
        (``ValueError`` for a table that does not hold one)."""
        try:
            raw_groups = np.asarray(doc["group_of"], dtype=np.float64)
            loc, scale, threshold, variance = (
                np.asarray(doc[k], dtype=np.float64) for k in ("loc", "scale", "threshold", "variance")
            )
            n_windows = doc["n_windows"]
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"estimator.json: novelty is not a novelty model ({exc})") from None
        if not (isinstance(n_windows, int) and not isinstance(n_windows, bool) and n_windows >= 0):
            raise ValueError(f"estimator.json: novelty's n_windows must be a whole number >= 0, got {n_windows!r}")
        if raw_groups.ndim != 1 or not np.isfinite(raw_groups).all() or (raw_groups != np.round(raw_groups)).any():
            raise ValueError("estimator.json: novelty's group_of must be whole numbers, one a feature")
        group_of = raw_groups.astype(np.int64)
        groups = len(threshold) if threshold.ndim == 1 else -1
        fits = (
            groups >= 1
            and group_of.shape == (n_features,)
            and loc.shape == scale.shape == (2 * n_features,)
            and variance.shape == (n_targets, groups)
            and set(group_of.tolist()) == set(range(groups))
        )
        if not fits:
            raise ValueError(
                f"estimator.json: novelty does not fit a model of {n_features} features, {n_targets} targets"
            )
        finite = all(np.isfinite(a).all() for a in (loc, scale, threshold, variance))
        if not finite or (scale <= 0).any() or (variance < 0).any():
            raise ValueError("estimator.json: novelty holds a non-finite number, a scale <= 0 or a variance < 0")
        return cls(group_of, loc, scale, threshold, variance, n_windows)


def fit_novelty(train: WindowSet, val: WindowSet, predict: PredictWithSigma, *, seed: int = 0) -> NoveltyModel:
    """The novelty model of an estimator whose calibrated prediction is ``predict``: the summaries'
    scale from ``train``'s windows, the thresholds and variances from ``val``'s (see the module)."""
    columns, held = sensor_groups(train.schema)
    group_of = np.empty(train.n_features, dtype=np.int64)
    for g, found in enumerate(columns):
        group_of[found] = g
    reference = window_summary(train.evenly_spaced(REFERENCE_WINDOWS).X)
    floors = np.repeat([MEAN_FLOOR, LOG_STD_FLOOR], train.n_features)
    groups, targets = len(columns), train.n_targets
    scaled = NoveltyModel(
        group_of=group_of,
        loc=reference.mean(axis=0),
        scale=np.maximum(reference.std(axis=0), floors),
        threshold=np.zeros(groups),
        variance=np.zeros((targets, groups)),
        n_windows=0,
    )
    check = val.evenly_spaced(FIT_WINDOWS)
    clean = np.asarray(check.X, dtype=np.float32)
    threshold = np.quantile(scaled.distances(clean), 1.0 - UNTOUCHED / groups, axis=0)
    rng = np.random.default_rng([seed, 0x5E])
    faulty = one_fault_each(clean, train, columns, rng)
    doubly = two_faults_each(clean, train, columns, held, rng)
    windows = np.concatenate([clean, faulty, doubly])
    mean, sigma = predict(windows)
    error = np.asarray(mean, dtype=np.float64) - np.concatenate([check.y, check.y, check.y])
    thresholded = dataclasses.replace(scaled, threshold=threshold)
    terms = thresholded.terms(windows)
    sigma = np.asarray(sigma, dtype=np.float64)
    variance = np.stack([_fit_variance(error[:, k] ** 2, sigma[:, k] ** 2, terms) for k in range(targets)])
    return dataclasses.replace(thresholded, variance=variance, n_windows=len(windows))


def one_fault_each(
    windows: np.ndarray, train: WindowSet, columns: list[np.ndarray], rng: np.random.Generator
) -> np.ndarray:
    """A copy of ``windows`` ``(n, L, F)`` (z-scored as ``train``'s) with one fault each, on one sensor
    group of ``columns`` drawn at random: dead, noisy or drifted, each a third of the windows."""
    out = np.array(windows, dtype=np.float32, copy=True)
    n = out.shape[0]
    faults = _Faults(train, rng)
    kinds = [int(k) for k in np.asarray(rng.integers(0, 3, size=n))]
    groups = [int(g) for g in np.asarray(rng.integers(0, len(columns), size=n))]
    for i, (kind, group) in enumerate(zip(kinds, groups)):
        faults.apply(out[i], columns[group], kind)
    return out


def two_faults_each(
    windows: np.ndarray,
    train: WindowSet,
    columns: list[np.ndarray],
    held: tuple[int, int] | None,
    rng: np.random.Generator,
) -> np.ndarray:
    """A copy of ``windows`` with two faults each, as ``one_fault_each``'s, on two sensor groups of
    ``columns`` drawn at random, never both of ``held`` (the right foot's halves, as
    ``sensor_groups`` gives them with ``columns``) together."""
    out = np.array(windows, dtype=np.float32, copy=True)
    n = out.shape[0]
    faults = _Faults(train, rng)
    for i in range(n):
        first = int(rng.integers(0, len(columns)))
        barred = {first} | (set(held) if held is not None and first in held else set())
        second = int(rng.choice([g for g in range(len(columns)) if g not in barred]))
        for group in (first, second):
            faults.apply(out[i], columns[group], int(rng.integers(0, 3)))
    return out


class _Faults:
    """One fault of a kind on one window's sensor group: dead (0), noisy (1) or drifted (2)."""

    def __init__(self, train: WindowSet, rng: np.random.Generator):
        self.dead, self.offset = fault_values(train)
        self.rng = rng

    def apply(self, window: np.ndarray, g: np.ndarray, kind: int) -> None:
        """Change ``window`` ``(L, F)`` in place on the columns ``g``."""
        rng = self.rng
        if kind == 0:
            window[:, g] = self.dead[g]
        elif kind == 1:
            window[:, g] += rng.normal(0.0, rng.uniform(*NOISE_RANGE), size=(len(window), len(g))).astype(np.float32)
        else:
            gain = (1.0 + rng.normal(0.0, DRIFT, size=len(g))).astype(np.float32)
            bias = rng.normal(0.0, DRIFT, size=len(g)).astype(np.float32)
            window[:, g] = drifted(window[:, g], gain, bias, self.offset[g])


def _fit_variance(squared: np.ndarray, base: np.ndarray, terms: np.ndarray) -> np.ndarray:
    """``v >= 0`` minimising ``mean(log(var) + squared / var)``, ``var = base + terms v`` (the Gaussian
    NLL up to constants), by L-BFGS-B within the bounds; fitted in units of the mean base variance,
    so that the optimiser's tolerances mean the same for every scale of error."""
    from scipy.optimize import minimize

    if not (np.isfinite(squared).all() and np.isfinite(base).all() and np.isfinite(terms).all()):
        raise ValueError("the novelty fit needs finite errors, sigmas and terms")
    if (base <= 0).any():
        raise ValueError("the novelty fit needs a positive calibrated sigma on every window")
    unit = float(np.mean(base))
    squared, base = squared / unit, base / unit

    def loss(v: np.ndarray) -> tuple[float, np.ndarray]:
        var = base + terms @ v
        gradient = terms.T @ (1.0 / var - squared / var**2) / len(var)
        return float(np.mean(np.log(var) + squared / var)), gradient

    start = np.zeros(terms.shape[1])
    found = minimize(loss, start, jac=True, method="L-BFGS-B", bounds=[(0.0, None)] * len(start))
    v = np.maximum(np.asarray(found.x, dtype=np.float64), 0.0)
    # An optimiser that stopped early may still have improved on no widening; never keep worse.
    return unit * v if loss(v)[0] <= loss(start)[0] else start
