"""Ridge regression on many more windows than features, the penalty chosen on validation windows.

The normal equations are accumulated chunk by chunk (``Gram``), so the windows' features never need
to be held at once and the cost is linear in their number: ``n p^2`` for the sums, one symmetric
eigendecomposition of the ``p x p`` correlation matrix, then every penalty costs only a few matrix
products. With the features standardised (by the training windows' mean and σ) the ridge solves

    (C + a I) w = c,   C = Z'Z / n,   c = Z'(y - ȳ) / n,

so ``a`` is the penalty relative to the number of windows (scikit-learn's ``alpha`` is ``n a``).
Each target takes the ``a`` of ``RELATIVE_ALPHAS`` with the lowest validation MSE. The weights are
returned in the raw features' units, the standardisation folded in.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

#: The penalties tried, relative to the number of training windows.
RELATIVE_ALPHAS = tuple(float(a) for a in np.logspace(-7, 0, 15))


class Gram:
    """Running sums of a stream of ``(X (k, p), y (k, t))`` chunks: what the normal equations need.

    The sums are of the features less ``shift``, the first chunk's mean, so that the covariance
    computed from them does not lose its digits to a large mean (a constant feature stays constant)."""

    def __init__(self, shift: np.ndarray, t: int):
        p = len(shift)
        self.shift = shift
        self.n = 0
        self.xx = np.zeros((p, p))
        self.x = np.zeros(p)
        self.xy = np.zeros((p, t))
        self.y = np.zeros(t)

    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64) - self.shift
        y = np.asarray(y, dtype=np.float64)
        self.n += len(x)
        # The chunk's product in float32 (half the time of float64; the shifted features are small,
        # so its rounding, about 1e-7 of an entry, is far below the smallest penalty's effect), summed
        # over the chunks in float64.
        x32 = x.astype(np.float32)
        self.xx += x32.T @ x32
        self.x += x.sum(axis=0)
        self.xy += x.T @ y
        self.y += y.sum(axis=0)


@dataclass(frozen=True)
class RidgeFit:
    """``y ≈ X @ coef.T + intercept``; ``alpha`` the relative penalty each target took, ``val_mse``
    (targets, penalties) the validation MSE of every one tried."""

    coef: np.ndarray  # (t, p)
    intercept: np.ndarray  # (t,)
    alpha: np.ndarray  # (t,)
    val_mse: np.ndarray  # (t, len(alphas))


def fit_ridge(
    chunks: Iterable[tuple[np.ndarray, np.ndarray]],
    x_val: np.ndarray,
    y_val: np.ndarray,
    alphas: tuple[float, ...] = RELATIVE_ALPHAS,
) -> RidgeFit:
    """Fit on the training ``chunks`` (``(X (k, p), y (k, t))`` each), choose each target's penalty on
    ``x_val (m, p)``, ``y_val (m, t)``. Peak memory: about three ``p x p`` float64 arrays."""
    gram: Gram | None = None
    for x, y in chunks:
        if gram is None:
            gram = Gram(np.asarray(x, dtype=np.float64).mean(axis=0), y.shape[1])
        gram.add(x, y)
    if gram is None or gram.n < 2:
        raise ValueError("ridge regression needs at least two training windows")
    n = gram.n
    shifted_mean, y_mean = gram.x / n, gram.y / n
    # The p x p matrices are computed in place in the Gram's own array (about 800 MB at 10,000
    # features): the covariance, then the correlation, then the eigendecomposition's input.
    second_moment = np.diag(gram.xx) / n
    correlation = gram.xx
    correlation /= n
    for start in range(0, len(correlation), 1024):  # less the mean's outer product, a block of rows at a time
        correlation[start : start + 1024] -= np.outer(shifted_mean[start : start + 1024], shifted_mean)
    variance = np.diag(correlation).copy()
    constant = variance <= 1e-12 * (1.0 + np.abs(second_moment))  # rounding, not spread
    correlation[constant, :] = 0.0
    correlation[:, constant] = 0.0  # a constant feature: its weight stays 0
    std = np.where(constant, 1.0, np.sqrt(np.clip(variance, 0.0, None)))
    correlation /= std[:, None]
    correlation /= std[None, :]
    c = np.where(constant[:, None], 0.0, gram.xy / n - np.outer(shifted_mean, y_mean)) / std[:, None]
    mean = shifted_mean + gram.shift
    eigenvalues, vectors = scipy.linalg.eigh(correlation, overwrite_a=True, check_finite=False)
    eigenvalues = np.clip(eigenvalues, 0.0, None)  # rounding leaves tiny negative ones
    projected = vectors.T @ c  # (p, t)
    val_projected = ((np.asarray(x_val, dtype=np.float64) - mean) / std) @ vectors  # (m, p)
    val_mse = np.empty((c.shape[1], len(alphas)))
    for k, a in enumerate(alphas):
        prediction = val_projected @ (projected / (eigenvalues + a)[:, None]) + y_mean
        val_mse[:, k] = ((prediction - y_val) ** 2).mean(axis=0)
    best = val_mse.argmin(axis=1)
    chosen = np.array([alphas[k] for k in best])
    weights = np.column_stack(
        [vectors @ (projected[:, j] / (eigenvalues + chosen[j])) for j in range(c.shape[1])]
    )  # (p, t), standardised units
    coef = (weights / std[:, None]).T
    return RidgeFit(coef=coef, intercept=y_mean - coef @ mean, alpha=chosen, val_mse=val_mse)
