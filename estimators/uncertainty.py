"""A predictive sigma for any point estimator, calibrated on validation walks.

Every built-in but ``mean`` learns its sigma the same way at the end of ``fit``, from its own errors
on validation windows (never on test windows):

1. **A variance model.** Per target, ``ln sigma^2 = ln b^2 + w . phi(mu)``: ``b`` is the estimator's
   own sigma where it has one (the EKF's posterior; 1 otherwise) and ``phi(mu) = (1, z, z^2)`` with
   ``z`` the prediction standardised over the calibration windows (and clipped to their range, so
   that a prediction outside it does not extrapolate the parabola). The errors are often larger at
   one end of a target's range (the softest ground, the steepest slope). ``w`` minimises the
   Gaussian negative log-likelihood of the errors of half the calibration windows, a convex problem
   in ``w`` solved by Newton's method.
2. **A conformal scale.** On the other half, ``scale`` is the split-conformal quantile of
   ``|error| / sigma`` at 95 % (the finite-sample level ``ceil((n + 1) 0.95) / n``) divided by 1.96,
   so that ``mu +- 1.96 sigma`` holds 95 % of those windows' truths whatever the shape of the errors.

The halves are whole walks (the even and the odd walks of the calibration set): windows of one walk
are correlated, and the conformal guarantee wants the scale's windows independent of the model's.
Because the sigma depends only on the prediction (and the estimator's own sigma), it is available
wherever the prediction is: in ``predict``, and in every streaming mode.

Two caveats. The validation windows also chose the model (the networks' early stopping, MiniRocket's
ridge penalty, the SVM's representation), so its errors there are a little smaller than on new
walks, and the sigma a little narrow. And with fewer than ``MIN_HALF`` windows in either half of the
walks (a tiny dataset) the halves are alternate windows of the same walks, which are not independent.

A plugin can calibrate itself the same way: call ``calibrate(val, raw_predict)`` at the end of its
``fit``, keep the ``SigmaModel`` as ``sigma_`` (``BaseEstimator.save`` and ``load`` keep it), and
return ``self._sigma(mean)`` from ``predict(X, return_std=True)`` (``self._sigma(mean, own)`` where
``raw_predict`` returned its own sigma ``own``, which the model rescales).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .windows import Windows, WindowSet

#: Validation windows (evenly spaced, at most) the sigma is calibrated on.
CALIBRATION_WINDOWS = 8000
#: The coverage the conformal scale is set for, and its two-sided normal quantile.
LEVEL = 0.95
Z_LEVEL = 1.959963984540054
#: Fewer windows than this in either half of the walks: the halves are alternate windows instead.
MIN_HALF = 50
#: Ridge on the slope terms of ``w`` (the intercept is free): keeps a flat error profile flat.
RIDGE = 1e-3
#: Newton iterations at most (it converges in well under ten on these problems).
NEWTON_STEPS = 50

#: ``raw_predict(X) -> (mean, base_sigma or None)``: the estimator before calibration.
RawPredict = Callable[[Windows], tuple[np.ndarray, "np.ndarray | None"]]


@dataclass(frozen=True)
class SigmaModel:
    """Per target ``sigma = scale * b * exp(w . phi(mu) / 2)``; arrays have one row per target."""

    coef: np.ndarray  # (T, 3): w for (1, z, z^2)
    center: np.ndarray  # (T,): mean of the predictions over the calibration windows
    spread: np.ndarray  # (T,): their standard deviation (z = (mu - center) / spread)
    low: np.ndarray  # (T,): the smallest and largest prediction seen, where mu is clipped
    high: np.ndarray
    scale: np.ndarray  # (T,): the conformal scale
    n_windows: int  # calibration windows used (both halves)

    def __call__(self, mean: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
        """The sigma ``(n, T)`` of predictions ``mean`` ``(n, T)`` (``base``: the estimator's own sigma)."""
        mean = np.asarray(mean, dtype=np.float64)
        z = self._z(mean)
        # Horner's form of w . (1, z, z^2), broadcast over the targets: a few microseconds for one
        # sample, which every streaming update pays.
        log_var = self.coef[:, 0] + z * (self.coef[:, 1] + z * self.coef[:, 2])
        if base is not None:
            log_var = log_var + _offset(base, mean.shape)
        return self.scale * np.exp(0.5 * log_var)

    def one(self, mean: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
        """``self(mean[None], base[None])[0]`` for one sample ``(T,)``, the same values: the
        arithmetic in Python floats (the same IEEE operations in the same order), numpy only for
        ``exp`` and ``log``, where a streaming update would otherwise pay a dozen numpy calls."""
        offsets = None if base is None else 2.0 * np.log(np.maximum(np.asarray(base, dtype=np.float64), 1e-12))
        halves = []
        for t, (low, high, center, spread, c0, c1, c2) in enumerate(self._rows):
            z = (min(max(float(mean[t]), low), high) - center) / spread
            log_var = c0 + z * (c1 + z * c2)
            if offsets is not None:
                log_var = log_var + float(offsets[t])
            halves.append(0.5 * log_var)
        return self.scale * np.exp(np.array(halves))

    @functools.cached_property
    def _rows(self) -> tuple[tuple[float, ...], ...]:
        """Per target: low, high, center, spread and the three coefficients, as Python floats."""
        return tuple(
            (float(lo), float(hi), float(c), float(sp), *(float(w) for w in coef))
            for lo, hi, c, sp, coef in zip(self.low, self.high, self.center, self.spread, self.coef)
        )

    def _z(self, mean: np.ndarray) -> np.ndarray:
        """The predictions clipped to the calibration range and standardised (np.clip is slower)."""
        return (np.minimum(np.maximum(mean, self.low), self.high) - self.center) / self.spread

    def to_document(self) -> dict[str, Any]:
        """A JSON-able table (``estimator.json``'s ``sigma``)."""
        arrays = ("coef", "center", "spread", "low", "high", "scale")
        return {**{k: np.asarray(getattr(self, k)).tolist() for k in arrays}, "n_windows": self.n_windows}

    @classmethod
    def from_document(cls, doc: Mapping[str, Any]) -> SigmaModel:
        """The model ``to_document`` wrote (``ValueError`` for a table that does not hold one)."""
        try:
            coef = np.asarray(doc["coef"], dtype=np.float64)
            rows = {k: np.asarray(doc[k], dtype=np.float64) for k in ("center", "spread", "low", "high", "scale")}
            n_windows = int(doc["n_windows"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"estimator.json: sigma is not a calibrated sigma model ({exc})") from None
        n_targets = len(coef) if coef.ndim == 2 else -1
        if coef.shape != (n_targets, 3) or any(v.shape != (n_targets,) for v in rows.values()):
            raise ValueError("estimator.json: sigma's arrays do not have one row per target")
        if not (np.isfinite(coef).all() and all(np.isfinite(v).all() for v in rows.values())):
            raise ValueError("estimator.json: sigma holds a non-finite number")
        if (rows["spread"] <= 0).any() or (rows["scale"] <= 0).any() or (rows["low"] > rows["high"]).any():
            raise ValueError("estimator.json: sigma's spread and scale must be positive, and low <= high")
        return cls(coef=coef, n_windows=n_windows, **rows)

    @property
    def n_targets(self) -> int:
        return len(self.coef)


def calibrate(val: WindowSet, raw_predict: RawPredict, *, windows: int = CALIBRATION_WINDOWS) -> SigmaModel:
    """The sigma of an estimator whose uncalibrated prediction is ``raw_predict``, fitted on up to
    ``windows`` evenly spaced windows of the validation set ``val``."""
    check = val.evenly_spaced(windows)
    mean, base = raw_predict(check.X)
    return fit_sigma(np.asarray(mean, np.float64) - check.y, mean, base, groups=check.walk_of())


def fit_sigma(
    error: np.ndarray, mean: np.ndarray, base: np.ndarray | None = None, *, groups: np.ndarray | None = None
) -> SigmaModel:
    """The ``SigmaModel`` of errors ``(n, T)`` of predictions ``mean`` ``(n, T)`` (``base``: the
    estimator's own sigma, ``(n, T)``; ``groups``: each window's walk, which decides the halves)."""
    error, mean = np.asarray(error, np.float64), np.asarray(mean, np.float64)
    if error.ndim != 2 or error.shape != mean.shape or len(error) < 2:
        raise ValueError(f"calibration needs (n >= 2, targets) errors and predictions, got {error.shape}, {mean.shape}")
    if not (np.isfinite(error).all() and np.isfinite(mean).all()):
        raise ValueError("calibration needs finite errors and predictions")
    usable = np.ones(len(error), dtype=bool)
    if base is not None:
        base = np.asarray(base, dtype=np.float64)
        if base.shape != error.shape:
            raise ValueError(f"the base sigma has shape {base.shape}, the errors {error.shape}")
        # A window whose own sigma is not finite and positive (a filter's variance rounded below
        # zero) says nothing about its scale: it is left out rather than poisoning the fit.
        usable = (np.isfinite(base) & (base > 0)).all(axis=1)
        if usable.sum() < 2:
            raise ValueError("calibration needs at least two windows with a finite, positive base sigma")
        error, mean, base = error[usable], mean[usable], base[usable]
        groups = None if groups is None else np.asarray(groups)[usable]
    first, second = _halves(len(error), groups)
    center, spread = mean.mean(axis=0), mean.std(axis=0)
    spread = np.where(spread > 1e-9, spread, 1.0)
    partial = SigmaModel(
        coef=np.zeros((error.shape[1], 3)),
        center=center,
        spread=spread,
        low=mean.min(axis=0),
        high=mean.max(axis=0),
        scale=np.ones(error.shape[1]),
        n_windows=len(error),
    )
    z, offset = partial._z(mean), _offset(base, mean.shape)
    phi = np.stack([np.ones_like(z), z, z * z], axis=-1)  # (n, T, 3)
    coef = np.stack(
        [_fit_log_variance(error[first, k] ** 2, phi[first, k], offset[first, k]) for k in range(error.shape[1])]
    )
    unscaled = dataclasses.replace(partial, coef=coef)
    sigma = unscaled(mean[second], None if base is None else base[second])
    scale = np.array([_conformal_scale(np.abs(error[second, k]) / sigma[:, k]) for k in range(error.shape[1])])
    return dataclasses.replace(unscaled, scale=scale)


def _halves(n: int, groups: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the variance model's windows and of the scale's: even and odd walks, or alternate
    windows when one of those has fewer than ``MIN_HALF``."""
    index = np.arange(n)
    if groups is not None:
        odd = np.asarray(groups) % 2 == 1
        if min(odd.sum(), (~odd).sum()) >= MIN_HALF:
            return index[~odd], index[odd]
    return index[0::2], index[1::2]


def _offset(base: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    """``ln b^2`` (zeros without a base sigma); a base sigma of zero is floored, not ``-inf``."""
    if base is None:
        return np.zeros(shape)
    base = np.asarray(base, dtype=np.float64)
    if base.shape != shape:
        raise ValueError(f"the base sigma has shape {base.shape}, the predictions {shape}")
    return 2.0 * np.log(np.maximum(base, 1e-12))


def _fit_log_variance(squared: np.ndarray, phi: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """``w`` minimising ``mean(eta + squared * exp(-eta)) + RIDGE |w[1:]|^2 / 2``, ``eta = offset + phi w``
    (the Gaussian NLL up to constants), by damped Newton steps."""
    # An exact zero error (a window the estimator gets right to the bit) must not pull eta to -inf.
    squared = np.maximum(squared, 1e-12 + 1e-9 * squared.mean())
    ridge = RIDGE * np.array([0.0, 1.0, 1.0])
    w = np.zeros(3)
    w[0] = math.log(float(np.mean(squared * np.exp(-offset))))

    def loss(w: np.ndarray) -> float:
        eta = offset + phi @ w
        return float(np.mean(eta + squared * np.exp(-eta)) + 0.5 * (ridge * w * w).sum())

    current = loss(w)
    for _ in range(NEWTON_STEPS):
        weight = squared * np.exp(-(offset + phi @ w))
        gradient = phi.T @ (1.0 - weight) / len(phi) + ridge * w
        hessian = (phi * weight[:, None]).T @ phi / len(phi) + np.diag(ridge + 1e-12)
        step = np.linalg.solve(hessian, gradient)
        t = 1.0
        while t > 1e-6 and loss(w - t * step) > current:
            t /= 2
        if t <= 1e-6:
            break
        w, previous, current = w - t * step, current, loss(w - t * step)
        if previous - current < 1e-12:
            break
    return w


def _conformal_scale(ratio: np.ndarray) -> float:
    """The split-conformal ``LEVEL`` quantile of ``|error| / sigma``, the ``ceil((n + 1) LEVEL)``-th
    smallest of the ``n`` (the largest when that is beyond ``n``), over ``Z_LEVEL`` (1 for a set that
    leaves it zero: every error exact)."""
    n = len(ratio)
    k = min(n, math.ceil((n + 1) * LEVEL))
    q = float(np.partition(np.asarray(ratio, dtype=np.float64), k - 1)[k - 1])
    return q / Z_LEVEL if q > 0 else 1.0
