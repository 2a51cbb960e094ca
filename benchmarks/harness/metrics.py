"""Error metrics: pure functions of arrays, no I/O, no plotting (cf. rliable's ``metrics.py``)."""

from __future__ import annotations

import numpy as np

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


def target_metrics(prediction: np.ndarray, truth: np.ndarray, scale: float, boundary_dist: np.ndarray) -> dict:
    """Metrics of one target: normalised errors ``(n,)``, the target's training sigma ``scale`` and
    each window's hip-to-boundary distance ``(n,)`` (m). Physical errors are normalised * scale."""
    error = np.asarray(prediction, np.float64) - np.asarray(truth, np.float64)
    out = error_summary(error)
    out.update({f"{k}_phys": v * scale for k, v in error_summary(error).items()})
    near = np.abs(np.asarray(boundary_dist)) < NEAR_BOUNDARY_M
    out["std_far"] = error_summary(error[~near])["std"]
    out["std_near"] = error_summary(error[near])["std"]
    out["std_far_phys"] = out["std_far"] * scale
    out["std_near_phys"] = out["std_near"] * scale
    out["share_near"] = float(near.mean()) if near.size else float("nan")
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
