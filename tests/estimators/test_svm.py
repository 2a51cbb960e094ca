"""The SVM's window representations: how its columns are scaled, and why small sensor errors do not
move every test window out of the support vectors' reach."""

import numpy as np

from walkbench.check import make_data
from walkbench.estimators.base import fit_estimator
from walkbench.estimators.svm import CONSTANT, MIN_SCALE, SVM, window_features
from walkbench.harness.shift import Shift, apply_sensors


def test_a_column_that_barely_moves_in_training_is_divided_by_the_floor_and_a_constant_one_weighs_nothing():
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.normal(0, 2.0, 500), rng.normal(0, 1e-5, 500), np.full(500, 3.0)])
    scaled, mean, std = SVM._standardised(x)
    assert np.isclose(std[0], x[:, 0].std()) and std[1] == MIN_SCALE and np.abs(scaled[:, 1]).max() < 1e-3
    assert np.all(scaled[:, 2] == 0.0)
    moved = (np.array([[0.0, 0.0, 50.0]]) - mean) / std  # whatever a constant column reads, it weighs 0
    assert moved[0, 2] == 0.0 and np.isfinite(moved).all()


def test_two_percent_force_noise_leaves_the_summary_svm_close_to_its_clean_estimates():
    train, val = make_data(window=12)
    spread = window_features(np.asarray(train.X, dtype=np.float64), "summary").std(axis=0)
    assert ((spread > CONSTANT) & (spread < MIN_SCALE)).any()  # columns that move less than the floor
    model = fit_estimator(SVM(**SVM.test_params(), representation="summary"), train, val)
    clean = model.predict(val.X)
    noisy = model.predict(apply_sensors(val, Shift("force noise", noise=0.02, group="forces")).X)
    assert noisy.std(axis=0).min() > 0.5 * clean.std(axis=0).min()  # not collapsed to the intercept
    assert np.abs(noisy - clean).mean() < 0.2 * np.abs(clean - clean.mean(axis=0)).mean()
