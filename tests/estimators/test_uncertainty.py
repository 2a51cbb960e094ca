"""The calibrated predictive sigma: what it fits, what it guarantees, and where it travels."""

import json

import numpy as np
import pytest

from walkbench.check import make_data
from walkbench.estimators.base import fit_estimator
from walkbench.estimators.mlp import MLP
from walkbench.estimators.uncertainty import LEVEL, SigmaModel, fit_sigma
from walkbench.harness.metrics import sigma_metrics


def _errors(n, rng, *, tail=None):
    """Predictions in [-2, 2] and errors whose sigma grows with the prediction (0.1 at -2, 0.5 at 2)."""
    mean = rng.uniform(-2, 2, size=(n, 1))
    sigma = 0.3 + 0.1 * mean
    noise = rng.standard_normal((n, 1)) if tail is None else rng.standard_t(tail, size=(n, 1))
    return noise * sigma, mean, sigma


def test_the_variance_model_finds_a_sigma_that_grows_with_the_prediction():
    rng = np.random.default_rng(0)
    error, mean, sigma = _errors(20_000, rng)
    model = fit_sigma(error, mean)
    grid = np.linspace(-1.8, 1.8, 7)[:, None]
    fitted = model(grid)[:, 0]
    assert np.all(np.diff(fitted) > 0), fitted
    assert np.allclose(fitted, 0.3 + 0.1 * grid[:, 0], rtol=0.1), fitted
    # Gaussian errors: the conformal scale is close to 1, and the sigma is calibrated at every level.
    assert 0.9 < model.scale[0] < 1.1
    fresh_error, fresh_mean, _ = _errors(20_000, rng)
    metrics = sigma_metrics(fresh_error[:, 0], model(fresh_mean)[:, 0])
    assert abs(metrics["coverage_68"] - 0.683) < 0.02 and abs(metrics["coverage_95"] - 0.95) < 0.01
    assert abs(metrics["z_std"] - 1.0) < 0.05


def test_the_conformal_scale_keeps_95_percent_for_heavy_tailed_errors():
    """Student-t errors with 3 degrees of freedom: a Gaussian fit alone would cover too few at 95 %."""
    rng = np.random.default_rng(1)
    error, mean, _ = _errors(20_000, rng, tail=3)
    model = fit_sigma(error, mean)
    fresh_error, fresh_mean, _ = _errors(40_000, rng, tail=3)
    metrics = sigma_metrics(fresh_error[:, 0], model(fresh_mean)[:, 0])
    assert abs(metrics["coverage_95"] - LEVEL) < 0.01, metrics
    assert metrics["coverage_68"] > 0.72  # the tails leave the centre over-covered, as it should say


def test_a_base_sigma_is_rescaled_not_replaced():
    """An estimator's own sigma 1.5 times too narrow (the EKF's stiffness) comes out calibrated."""
    rng = np.random.default_rng(2)
    n = 20_000
    mean = rng.uniform(-1, 1, size=(n, 1))
    own = rng.uniform(0.1, 1.0, size=(n, 1))  # varies window to window, independently of mean
    error = rng.standard_normal((n, 1)) * own * 1.5
    model = fit_sigma(error, mean, own)
    before = sigma_metrics(error[:, 0], own[:, 0])["z_std"]
    after = sigma_metrics(error[:, 0], model(mean, own)[:, 0])["z_std"]
    assert abs(before - 1.5) < 0.05 and abs(after - 1.0) < 0.05
    assert np.allclose(model(mean, own) / own, 1.5, rtol=0.1)  # the base's shape is kept


def test_predictions_outside_the_calibration_range_do_not_extrapolate():
    rng = np.random.default_rng(3)
    error, mean, _ = _errors(5_000, rng)
    model = fit_sigma(error, mean)
    inside = model(np.array([[2.0 * np.sign(v)] for v in (-1, 1)]))
    far = model(np.array([[-40.0], [40.0]]))
    assert np.allclose(far, model(mean[[mean[:, 0].argmin(), mean[:, 0].argmax()]]))
    assert np.isfinite(far).all() and np.allclose(far, inside, rtol=0.05)


def test_the_halves_are_whole_walks_when_there_are_enough():
    """The scale's windows come from other walks than the variance model's: with the walks'
    error levels kept apart, the model that saw only even walks is rescaled by the odd ones."""
    rng = np.random.default_rng(4)
    n = 4_000
    groups = np.repeat(np.arange(8), n // 8)
    mean = rng.uniform(-1, 1, size=(n, 1))
    error = rng.standard_normal((n, 1)) * np.where(groups % 2 == 1, 2.0, 1.0)[:, None]
    model = fit_sigma(error, mean, groups=groups)
    assert 1.8 < model.scale[0] < 2.2  # fitted on the even walks (sigma 1), scaled on the odd (sigma 2)
    interleaved = fit_sigma(error, mean)  # without walks: alternate windows, both levels in each half
    assert 0.9 < interleaved.scale[0] < 1.2


def test_fit_sigma_refuses_bad_input():
    with pytest.raises(ValueError, match="finite"):
        fit_sigma(np.array([[np.nan], [0.0]]), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="errors and predictions"):
        fit_sigma(np.zeros((3, 1)), np.zeros((3, 2)))


def test_the_model_round_trips_through_json_and_rejects_a_damaged_table():
    rng = np.random.default_rng(5)
    error, mean, _ = _errors(2_000, rng)
    model = fit_sigma(np.hstack([error, 2 * error]), np.hstack([mean, -mean]))
    again = SigmaModel.from_document(json.loads(json.dumps(model.to_document())))
    assert np.array_equal(again(mean.repeat(2, axis=1)), model(mean.repeat(2, axis=1)))
    damaged = {**model.to_document(), "scale": [1.0, -1.0]}
    with pytest.raises(ValueError, match="positive"):
        SigmaModel.from_document(damaged)
    with pytest.raises(ValueError, match="not a calibrated sigma"):
        SigmaModel.from_document({"coef": [[0, 0, 0]]})
    with pytest.raises(ValueError, match="one row per target"):
        SigmaModel.from_document({**model.to_document(), "center": [0.0]})


def test_a_fitted_estimator_has_a_sigma_calibrated_on_validation_and_saves_it(tmp_path):
    train, val = make_data(window=5)
    estimator = fit_estimator(MLP(**MLP.test_params()), train, val)
    assert estimator.sigma_ is not None and estimator.sigma_.n_windows == len(val)
    mean, std = estimator.predict(train.X, return_std=True)
    assert np.array_equal(mean, estimator.predict(train.X)) and (std > 0).all()
    estimator.save(tmp_path / "model")
    document = json.loads((tmp_path / "model" / "estimator.json").read_text())
    assert document["sigma"]["n_windows"] == len(val)
    again = MLP.load(tmp_path / "model")
    assert np.array_equal(again.predict(train.X, return_std=True)[1], std)
    # A model saved before it had a sigma (no table) loads, and says it has none.
    del document["sigma"]
    (tmp_path / "model" / "estimator.json").write_text(json.dumps(document))
    with pytest.raises(NotImplementedError, match="no predictive sigma"):
        MLP.load(tmp_path / "model").predict(train.X, return_std=True)


def test_the_conformal_quantile_is_the_ceil_n_plus_1_times_95_percent_th_smallest():
    from walkbench.estimators.uncertainty import Z_LEVEL, _conformal_scale

    assert _conformal_scale(np.arange(1.0, 101.0)) == pytest.approx(96 / Z_LEVEL)  # ceil(101 * 0.95) = 96
    assert _conformal_scale(np.arange(1.0, 1501.0)[::-1]) == pytest.approx(1426 / Z_LEVEL)
    assert _conformal_scale(np.arange(1.0, 11.0)) == pytest.approx(10 / Z_LEVEL)  # ceil(11 * 0.95) = 11 > n
    assert _conformal_scale(np.zeros(20)) == 1.0


def test_windows_whose_own_sigma_is_not_finite_and_positive_are_left_out():
    rng = np.random.default_rng(6)
    error, mean, sigma = _errors(4_000, rng)
    own = np.ones_like(mean)
    own[::100] = np.nan
    own[1::100] = 0.0
    model = fit_sigma(error, mean, own)
    assert np.isfinite(model.coef).all() and model.n_windows == 4_000 - 80
    assert np.allclose(model(mean, np.ones_like(mean)), fit_sigma(error[own[:, 0] == 1], mean[own[:, 0] == 1])(mean))
    with pytest.raises(ValueError, match="finite, positive base"):
        fit_sigma(error[:10], mean[:10], np.full((10, 1), np.nan))


def test_a_sigma_attribute_of_another_kind_is_not_taken_for_the_calibration(tmp_path):
    """A plugin that kept something else under ``sigma_`` (a noise level) still saves and streams."""
    train, val = make_data(window=5)
    estimator = fit_estimator(MLP(**MLP.test_params()), train, val)
    estimator.sigma_ = 0.3
    with pytest.raises(NotImplementedError):
        estimator.predict(train.X, return_std=True)
    estimator.save(tmp_path / "model")
    assert "sigma" not in json.loads((tmp_path / "model" / "estimator.json").read_text())


def test_a_saved_sigma_for_another_number_of_targets_is_refused(tmp_path):
    train, val = make_data(window=5)
    estimator = fit_estimator(MLP(**MLP.test_params()), train, val)
    estimator.save(tmp_path / "model")
    path = tmp_path / "model" / "estimator.json"
    document = json.loads(path.read_text())
    document["sigma"] = {k: v[:1] if isinstance(v, list) else v for k, v in document["sigma"].items()}
    path.write_text(json.dumps(document))
    with pytest.raises(ValueError, match="sigma has 1 target"):
        MLP.load(tmp_path / "model")
