"""Error metrics: pure functions of arrays, no I/O, no plotting (cf. rliable's ``metrics.py``)."""

from __future__ import annotations

import numpy as np

from walkbench.estimators.uncertainty import Z_LEVEL

NEAR_BOUNDARY_M = 0.5  # a window is "near" when its last sample has the hip within this of a boundary


def error_summary(error: np.ndarray) -> dict[str, float]:
    """``mean``, ``std``, ``rmse``, ``mae`` of errors ``(n,)``."""
    error = np.asarray(error, dtype=np.float64)
    if error.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "rmse": float("nan"), "mae": float("nan")}
    return {
        "mean": float(error.mean()),
        "std": float(error.std()),
        "rmse": float(np.sqrt((error**2).mean())),
        "mae": float(np.abs(error).mean()),
    }


def target_metrics(
    prediction: np.ndarray,
    truth: np.ndarray,
    scale: float,
    boundary_dist: np.ndarray,
    label_seen: np.ndarray | None = None,
    sigma: np.ndarray | None = None,
) -> dict:
    """Metrics of one target: normalised errors ``(n,)``, the target's training sigma ``scale``,
    each window's hip-to-boundary distance ``(n,)`` (m) and whether its label was seen ``(n,)``
    (``observability``; None: the dataset does not say, and those metrics are NaN), and the
    predictive sigma ``(n,)`` (``sigma_metrics``; None: the estimator has none). Physical errors
    are normalised * scale."""
    error = np.asarray(prediction, np.float64) - np.asarray(truth, np.float64)
    out = error_summary(error)
    out.update({f"{k}_phys": v * scale for k, v in error_summary(error).items()})
    near = np.abs(np.asarray(boundary_dist)) < NEAR_BOUNDARY_M
    out["std_far"] = error_summary(error[~near])["std"]
    out["std_near"] = error_summary(error[near])["std"]
    out["std_far_phys"] = out["std_far"] * scale
    out["std_near_phys"] = out["std_near"] * scale
    out["share_near"] = float(near.mean()) if near.size else float("nan")
    if label_seen is None:
        out.update(dict.fromkeys(OBSERVABILITY, float("nan")))
    else:
        out.update(observability(error, label_seen, scale))
    out.update(sigma_metrics(error, sigma))
    return out


def observability(error: np.ndarray, label_seen: np.ndarray, scale: float) -> dict[str, float]:
    """How the error splits between windows whose label could be sensed and those whose could not.

    ``error`` ``(n,)`` normalised errors, ``label_seen`` ``(n,)`` bool at each window's last sample
    (whether a sole vertex touches, or has touched since the hip entered it, the segment under the
    hip), ``scale`` the target's training sigma. ``std_seen`` / ``std_unseen`` (NaN for an empty
    group), their ``_phys`` variants, and ``share_unseen``, the fraction of windows not seen (NaN
    with no window)."""
    error = np.asarray(error, dtype=np.float64)
    seen = np.asarray(label_seen, dtype=bool)
    out = {"std_seen": error_summary(error[seen])["std"], "std_unseen": error_summary(error[~seen])["std"]}
    out["std_seen_phys"] = out["std_seen"] * scale
    out["std_unseen_phys"] = out["std_unseen"] * scale
    out["share_unseen"] = float((~seen).mean()) if seen.size else float("nan")
    return out


#: The metrics ``observability`` computes (null, with a reason, for a dataset without ``label_seen``).
OBSERVABILITY = ("std_seen", "std_unseen", "std_seen_phys", "std_unseen_phys", "share_unseen")


#: Nominal coverages (percent) of the central intervals ``mu +- z sigma`` whose observed coverage is
#: a metric ``coverage_<p>`` (the reliability diagram's points). ``coverage_68`` is ``mu +- sigma``
#: (68.27 %), ``coverage_95`` is ``mu +- 1.96 sigma``.
COVERAGE_LEVELS = (10, 20, 30, 40, 50, 60, 68, 70, 80, 90, 95, 99)
#: The metrics ``sigma_metrics`` computes (null, with a reason, for an estimator without a sigma).
SIGMA_METRICS = ("nll", "z_std", *(f"coverage_{p}" for p in COVERAGE_LEVELS))


#: The half-width, in sigmas, of the central 95 % interval of a Gaussian (the level the estimators'
#: sigma is calibrated for).
Z_95 = Z_LEVEL


def nominal(level: int) -> float:
    """The coverage a Gaussian gives the interval that ``coverage_<level>`` counts (0.6827 for 68)."""
    return 0.682689492137086 if level == 68 else level / 100


def sigma_metrics(error: np.ndarray, sigma: np.ndarray | None) -> dict[str, float]:
    """How well a predictive sigma ``sigma`` ``(n,)`` describes normalised errors ``(n,)``: ``nll``,
    the Gaussian negative log-likelihood a window (nats, normalised units; lower is better);
    ``z_std``, the standard deviation of ``error / sigma`` (1 for a calibrated sigma, above 1 for one
    too narrow); ``coverage_<p>``, the fraction of windows whose truth lies in the central interval
    of nominal coverage ``p`` (``nominal``). All NaN without a sigma, or with one that is not finite
    and positive on every window."""
    from scipy.stats import norm

    error = np.asarray(error, dtype=np.float64)
    if sigma is None or error.size == 0:
        return dict.fromkeys(SIGMA_METRICS, float("nan"))
    sigma = np.asarray(sigma, dtype=np.float64)
    if sigma.shape != error.shape or not (np.isfinite(sigma).all() and (sigma > 0).all()):
        return dict.fromkeys(SIGMA_METRICS, float("nan"))
    z = np.abs(error) / sigma
    out = {
        "nll": float(np.mean(0.5 * np.log(2 * np.pi * sigma**2) + 0.5 * z**2)),
        "z_std": float((error / sigma).std()),
    }
    for level in COVERAGE_LEVELS:
        out[f"coverage_{level}"] = float(np.mean(z <= norm.ppf(0.5 + nominal(level) / 2)))
    return out


def last_step_loss(prediction: np.ndarray, truth: np.ndarray) -> float:
    """MSE of ``(n, targets)`` predictions, summed over targets (the many-to-one validation loss)."""
    error = np.asarray(prediction, np.float64) - np.asarray(truth, np.float64)
    return float((error**2).mean(axis=0).sum())


def select_trial(losses) -> int:
    """Index of the trial with the lowest validation loss (the thesis protocol)."""
    return int(np.nanargmin(np.asarray(losses, dtype=np.float64)))


def binned_std(error: np.ndarray, x: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Error sigma in each bin of ``x`` between consecutive ``edges`` (NaN where a bin is empty)."""
    index = np.digitize(x, edges) - 1
    return np.array([np.std(error[index == k]) if np.any(index == k) else np.nan for k in range(len(edges) - 1)])


def bootstrap_ci(values, *, level: float = 0.95, n_resamples: int = 2000, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values`` (n,); (nan, nan) when empty."""
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan")
    if values.size == 1:
        return float(values[0]), float(values[0])
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, values.size, size=(n_resamples, values.size))].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    return float(np.quantile(means, alpha)), float(np.quantile(means, 1.0 - alpha))
