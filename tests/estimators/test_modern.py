"""The temporal convolutional encoder and MiniRocket: their window limits and what they keep."""

import numpy as np
import pytest
import torch

from walkbench.check import make_data
from walkbench.estimators.base import fit_estimator
from walkbench.estimators.rocket import MIN_WINDOW, Rocket
from walkbench.estimators.tcn import LAYERS, TCN, TemporalConvNet, output_length, receptive_field


def test_the_receptive_field_is_the_shortest_window_the_stack_takes():
    field = receptive_field()
    assert field == 13  # 5 + (3 - 1) * 2 + (3 - 1) * 2
    assert output_length(field) == 1 and output_length(field - 1) < 1
    assert receptive_field(((3, 1),)) == 3 and receptive_field(((4, 4), (2, 1))) == 8
    assert output_length(30) == 9


@pytest.mark.parametrize("window", [13, 30])
def test_the_tcn_maps_windows_to_one_output_per_target(window):
    net = TemporalConvNet(window, 45, 16, 2, dropout=0.0)
    assert net(torch.zeros(4, window, 45)).shape == (4, 2)
    assert [conv.kernel_size[0] for conv in net.convs if isinstance(conv, torch.nn.Conv1d)] == [k for k, _ in LAYERS]


def test_the_tcn_declines_windows_shorter_than_its_receptive_field():
    skipped, reason = TCN().skip({"window": 12, "width": 128})
    assert skipped and "13 samples" in reason and "window 12" in reason
    assert TCN().skip({"window": 13, "width": 128}) == (False, None)
    assert TCN().skip({"window": 30, "width": 0})[0]  # the networks' own check still applies


def test_rocket_declines_windows_shorter_than_its_kernels():
    skipped, reason = Rocket().skip({"window": MIN_WINDOW - 1})
    assert skipped and f"{MIN_WINDOW} taps" in reason
    assert Rocket().skip({"window": MIN_WINDOW}) == (False, None)
    train, val = make_data(window=MIN_WINDOW - 1)
    with pytest.raises(ValueError, match="at least 9 samples"):
        Rocket(**Rocket.test_params()).fit(train, val)


def test_rocket_leaves_numpy_s_global_generator_as_it_was():
    train, val = make_data(window=MIN_WINDOW)
    np.random.seed(123)
    expected = np.random.random()
    np.random.seed(123)
    fit_estimator(Rocket(**Rocket.test_params()), train, val)
    assert np.random.random() == expected


def test_rocket_fits_a_ridge_on_its_features_and_refuses_a_state_that_does_not_match(tmp_path):
    train, val = make_data(window=12)
    model = fit_estimator(Rocket(**Rocket.test_params()), train, val)
    assert model.n_features_ == len(model.parameters_[4]) == 168
    assert model.n_train_ == min(120, len(train.ends)) and model.alpha_.shape == (train.n_targets,)
    model.save(tmp_path / "m")
    arrays = dict(np.load(tmp_path / "m" / "state.npz"))
    arrays["coef"] = arrays["coef"][:, :10]
    np.savez(tmp_path / "m" / "state.npz", **arrays)
    with pytest.raises(ValueError, match="do not match"):
        Rocket.load(tmp_path / "m")


def test_ridge_recovers_a_linear_map_and_chunking_changes_nothing():
    from walkbench.estimators.ridge import fit_ridge

    rng = np.random.default_rng(0)
    x = rng.normal(size=(3000, 6)) * [1, 2, 3, 4, 5, 0] + [0, 1, -1, 2, 0, 7]  # the last one constant
    w = np.array([[1.0, -0.5, 0.25, 0.0, 2.0, 0.0], [0.0, 1.0, 0.0, -1.0, 0.0, 0.0]])
    y = x @ w.T + [3.0, -2.0] + 0.01 * rng.normal(size=(3000, 2))
    x_val, y_val = x[2500:], y[2500:]
    whole = fit_ridge([(x[:2500], y[:2500])], x_val, y_val)
    np.testing.assert_allclose(  # one penalty for both, so that a near-tie cannot pick two
        fit_ridge([(x[k : k + 250], y[k : k + 250]) for k in range(0, 2500, 250)], x_val, y_val, (1e-4,)).coef,
        fit_ridge([(x[:2500], y[:2500])], x_val, y_val, (1e-4,)).coef,
        rtol=1e-6,  # the chunks' products are float32
        atol=1e-7,
    )
    np.testing.assert_allclose(whole.coef[:, :5], w[:, :5], atol=2e-3)
    assert np.all(whole.coef[:, 5] == 0.0)  # a constant feature takes no weight
    np.testing.assert_allclose(whole.intercept + whole.coef[:, :5] @ x[0, :5] - 7 * whole.coef[:, 5], y[0], atol=0.05)
    assert whole.val_mse.shape == (2, 15) and whole.alpha.shape == (2,)


def test_ridge_takes_a_larger_penalty_where_the_features_are_noise():
    from walkbench.estimators.ridge import fit_ridge

    rng = np.random.default_rng(1)
    x = rng.normal(size=(400, 50))
    y = np.column_stack([x[:, 0], rng.normal(size=400)])  # the second target is unrelated noise
    fit = fit_ridge([(x[:300], y[:300])], x[300:], y[300:])
    assert fit.alpha[1] > fit.alpha[0]
