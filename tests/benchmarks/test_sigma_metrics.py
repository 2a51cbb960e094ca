"""The sigma metrics of a run, and how the runner asks an estimator for its sigma."""

import numpy as np
import pytest

from walkbench.estimators.calling import predict_with_sigma
from walkbench.harness import metrics
from walkbench.harness.runner import SIGMA_INVALID, SIGMA_NONE, no_sigma


def test_the_sigma_metrics_of_known_errors():
    error = np.array([0.5, -1.5, 2.5, -0.2])
    std = np.ones(4)
    out = metrics.sigma_metrics(error, std)
    assert out["coverage_68"] == 0.5 and out["coverage_95"] == 0.75 and out["coverage_99"] == 1.0
    assert out["nll"] == pytest.approx(np.mean(0.5 * np.log(2 * np.pi) + 0.5 * error**2))
    assert out["z_std"] == pytest.approx(error.std())
    assert np.diff([out[f"coverage_{p}"] for p in (10, 50, 68, 95, 99)]).min() >= 0
    for bad in (None, np.zeros(4), np.array([1.0, np.nan, 1.0, 1.0]), np.ones(3)):
        assert all(np.isnan(v) for v in metrics.sigma_metrics(error, bad).values())


class _Plain:
    """A plugin's predict as it may be written: without ``return_std``, or ignoring it."""

    def __init__(self, kind):
        self.kind = kind

    def predict(self, X, **kwargs):
        mean = np.zeros((len(X), 2))
        if self.kind == "no keyword" and kwargs:
            raise TypeError("predict() got an unexpected keyword argument 'return_std'")
        if self.kind == "wrong shape" and kwargs:
            return mean, np.ones((len(X), 1))
        if self.kind == "negative" and kwargs:
            return mean, -np.ones((len(X), 2))
        return mean


@pytest.mark.parametrize("kind", ["no keyword", "ignores it", "wrong shape"])
def test_an_estimator_without_a_usable_sigma_gets_its_mean_and_none(kind):
    mean, std = predict_with_sigma(_Plain(kind), np.zeros((5, 3, 4)))
    assert mean.shape == (5, 2) and std is None and no_sigma(std) == SIGMA_NONE


def test_a_sigma_that_is_not_positive_is_kept_but_named_invalid():
    mean, std = predict_with_sigma(_Plain("negative"), np.zeros((5, 3, 4)))
    assert std.shape == (5, 2) and no_sigma(std) == SIGMA_INVALID and no_sigma(np.ones((5, 2))) is None
