"""Calling an estimator the way walkbench does, in one place: the harness's runs and evaluations, the
online streamers and the conformance suite all go through these, so that each tolerates the same
estimators (a plugin without a predictive σ, or one written before ``progress`` or ``threads``).

- ``fit_estimator`` (from ``base``): ``fit`` with a ``progress`` reporter only where ``fit`` takes one.
- ``predict_with_sigma``: ``predict(X, return_std=True)``, with every fallback to "no σ".
- ``hold_torch_threads``: torch's process-wide thread count, for an estimator without a ``threads``
  parameter of its own.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from .base import fit_estimator

__all__ = ["fit_estimator", "hold_torch_threads", "predict_with_sigma"]


def predict_with_sigma(estimator: Any, X: Any) -> tuple[np.ndarray, np.ndarray | None]:
    """``predict(X, return_std=True)`` as float arrays; the sigma is ``None`` for an estimator that
    has none: one that raises ``NotImplementedError``, whose ``predict`` takes no ``return_std``
    (``TypeError``; a plugin written before sigmas were asked for), that returns no ``(mean, std)``
    pair, or a sigma of another shape than the mean."""
    try:
        out = estimator.predict(X, return_std=True)
    except (NotImplementedError, TypeError):
        return np.asarray(estimator.predict(X), dtype=np.float64), None
    if not (isinstance(out, tuple) and len(out) == 2):
        return np.asarray(out, dtype=np.float64), None
    mean = np.asarray(out[0], dtype=np.float64)
    std = np.asarray(out[1], dtype=np.float64)
    return mean, (std if std.shape == mean.shape else None)


def hold_torch_threads(threads: int) -> None:
    """Torch's process-wide intra-op thread count, where torch is loaded: the ``threads`` setting for
    an estimator without a ``threads`` parameter (walkbench never imports torch for it, so an
    estimator that does not use torch pays nothing)."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(threads)
