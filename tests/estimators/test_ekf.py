"""The system-identification EKF: its contract, its persistence, and that its physics beats the mean."""

import numpy as np
import pytest

from walkbench.estimators.base import fit_estimator
from walkbench.estimators.dataset_info import DatasetInfo
from walkbench.estimators.ekf import EKF, PARAM_BOUNDS, model_constants
from walkbench.estimators.params import InvalidParameter
from walkbench.estimators.windows import WindowSet
from walkbench.harness.data import load_splits
from walkbench.harness.dataset_info import dataset_info


@pytest.fixture(scope="session")
def ekf_data(tmp_path_factory):
    """12 walks of 20 s (9 train, 2 val, 1 test): small, but several segments of each kind."""
    from walkbench.simulation.dataset import generate, make_config

    return generate(make_config("quick", episodes=12, seconds=20, seed=3), tmp_path_factory.mktemp("ekf"), jobs=2)


@pytest.fixture(scope="module")
def splits(ekf_data):
    return load_splits(ekf_data, window=30, features="all", targets="both")


@pytest.fixture(scope="module")
def fitted(splits):
    return EKF(**EKF.test_params()).fit(splits.train, splits.val)


def test_predicts_finite_normalised_values_of_the_right_shape(splits, fitted):
    windows = splits.test.evenly_spaced(40)
    out = fitted.predict(windows.X)
    assert out.shape == (40, 2) and np.isfinite(out).all()
    single = fitted.predict(np.asarray(windows.X[3]))
    assert single.shape == (1, 2) and np.allclose(single[0], out[3])
    assert fitted.n_params_ is None and fitted.fitted_


def test_return_std_gives_a_positive_posterior_sigma(splits, fitted):
    mean, std = fitted.predict(splits.test.evenly_spaced(20).X, return_std=True)
    assert mean.shape == std.shape == (20, 2)
    assert np.isfinite(std).all() and (std > 0).all()
    assert (std < 3).all()  # the posterior is never wider than the terrain's own spread (~1.2)


def test_any_window_length_gives_finite_output(splits):
    for window in (1, 5):
        train = splits.train.with_window(window)
        estimator = EKF(**EKF.test_params()).fit(train, splits.val)
        out = estimator.predict(splits.test.with_window(window).evenly_spaced(10).X)
        assert out.shape == (10, 2) and np.isfinite(out).all()


def test_save_and_load_give_the_same_predictions(splits, fitted, tmp_path):
    fitted.save(tmp_path / "ekf")
    again = EKF.load(tmp_path / "ekf")
    windows = splits.test.evenly_spaced(15).X
    first, first_std = fitted.predict(windows, return_std=True)
    second, second_std = again.predict(windows, return_std=True)
    assert np.array_equal(first, second) and np.array_equal(first_std, second_std)
    assert not list((tmp_path / "ekf").glob("*.pkl"))


def test_the_same_seed_gives_the_same_bytes(splits):
    windows = splits.test.evenly_spaced(10).X
    first = EKF(**EKF.test_params(), seed=4).fit(splits.train, splits.val).predict(windows)
    second = EKF(**EKF.test_params(), seed=4).fit(splits.train, splits.val).predict(windows)
    assert np.array_equal(first, second)


def test_skips_a_single_feature_group_and_refuses_to_fit_one(ekf_data):
    estimator = EKF()
    assert "width" not in estimator.param_names() and not estimator.trains_in_epochs
    for group in ("state", "forces"):
        skipped, reason = estimator.skip({"window": 30, "width": 8, "features": group, "targets": "both"})
        assert skipped and "both feature groups" in reason
    assert estimator.skip({"window": 30, "width": 8, "features": "all", "targets": "slope"}) == (False, None)
    state_only = load_splits(ekf_data, window=3, features="state", targets="both")
    with pytest.raises(ValueError, match="force"):
        EKF().fit(state_only.train, state_only.val)


def test_one_target_at_a_time(ekf_data):
    for targets in ("slope", "compliance"):
        s = load_splits(ekf_data, window=10, features="all", targets=targets)
        estimator = fit_estimator(EKF(**EKF.test_params()), s.train, s.val)
        out, std = estimator.predict(s.test.evenly_spaced(10).X, return_std=True)
        assert out.shape == std.shape == (10, 1) and np.isfinite(out).all()
        streamer = estimator.stream("stateful")
        streamed = [streamer.update(sample) for sample in s.test.features[:10]]
        assert all(e.mean.shape == e.sigma.shape == (1,) and np.isfinite(e.mean).all() for e in streamed)


def _without_info(train, info=None):
    """``train``'s windows with no manifest, and ``info`` as the dataset's constants."""
    return WindowSet(
        train.features,
        train.targets,
        train.walk_starts,
        train.window,
        train.schema,
        train.target_names,
        train.feature_mean,
        train.feature_std,
        train.target_mean,
        train.target_std,
        manifest={},
        info=info,
    )


def test_the_constants_come_from_the_typed_info_the_harness_built(splits, ekf_data):
    from walkbench.simulation.dataset import load_manifest

    info = splits.train.info
    assert isinstance(info, DatasetInfo) and info == dataset_info(load_manifest(ekf_data))
    assert (
        splits.val.info is info
        and splits.train.subset([0, 1]).info is info
        and splits.train.with_window(5).info is info
    )
    const = model_constants(info)
    assert const["dt"] == 1 / 30 and const["kd_ratio"] == 0.1 and len(const["sole_x"]) == 22
    assert const["sole_x"][0] == -0.06 and const["sole_x"][-1] == pytest.approx(0.19)
    assert const["kp_range"] == [1000.0, 3000.0] and const["segment_length"] == 4.0


def test_a_manifest_without_physics_falls_back_to_the_simulator_defaults(splits):
    from walkbench.simulation.config import SimConfig

    defaults = SimConfig()
    bare = dataset_info({})
    assert bare == dataset_info({"physics": {}, "config": {"sim": {}}})
    assert bare.rate_hz == defaults.sensors.rate_hz and bare.sole_vertices == defaults.body.n_sole_vertices
    assert bare.kd_ratio == defaults.contact.kd_ratio and bare.stiffness == defaults.terrain.stiffness
    assert bare.foot_length == defaults.body.foot_length and bare.slope_max == defaults.terrain.slope_max
    # the physics block is read first, then the config
    assert dataset_info({"physics": {"rate_hz": 60.0}, "config": {"sim": {"sensors": {"rate_hz": 50.0}}}}).rate_hz == 60
    assert dataset_info({"config": {"sim": {"sensors": {"rate_hz": 50.0}}}}).rate_hz == 50
    out = EKF(**EKF.test_params()).fit(_without_info(splits.train, bare), splits.val)
    assert np.isfinite(out.predict(splits.test.evenly_spaced(10).X)).all()


def test_a_window_set_without_info_is_refused_in_words(splits):
    with pytest.raises(ValueError, match="physical constants"):
        EKF(**EKF.test_params()).fit(_without_info(splits.train), splits.val)


def test_beats_the_mean_on_both_targets(splits):
    """On this dataset the EKF's error sigma is ~0.4 (slope) and ~0.75 (kp); the mean's is ~1.0-1.3.

    The bounds leave room for small changes, not for a filter that has stopped working.
    """
    windows = splits.test.evenly_spaced(150)
    error = EKF(fit_windows=40, calibration_windows=200).fit(splits.train, splits.val).predict(windows.X) - windows.y
    rmse, mean_rmse = np.sqrt((error**2).mean(axis=0)), np.sqrt((windows.y**2).mean(axis=0))
    assert error.std(axis=0)[0] < 0.6 and rmse[0] < 0.6 * mean_rmse[0], (rmse, mean_rmse)
    assert error.std(axis=0)[1] < 0.9 and rmse[1] < 0.9 * mean_rmse[1], (rmse, mean_rmse)


# -- the stateful streamer -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def streaming(splits):
    """The three-model EKF fitted as the harness fits it (``input_shape_`` recorded), and a test walk."""
    estimator = fit_estimator(EKF(fit_windows=12, calibration_windows=200), splits.train, splits.val)
    test = splits.test
    return estimator, test.features[test.walk_starts[0] : test.walk_starts[1]]


def test_the_ekf_streams_statefully_and_exactly(streaming):
    estimator, walk = streaming
    assert EKF.stream_modes == ("stateful",)
    assert estimator.stream("stateful").mode == "stateful" and estimator.stream("exact").mode == "exact"


def test_without_forgetting_a_stream_from_the_walks_start_is_the_window_filter(streaming):
    """The lean update equals filterpy's to rounding: k samples streamed are predict on those k samples."""
    import math

    from walkbench.estimators.ekf_stream import EKFStreamer

    estimator, walk = streaming
    streamer = EKFStreamer(estimator, estimator.input_shape_, weight_memory=math.inf)
    streamer.reset()
    out = [streamer.update(sample) for sample in walk[:30]]
    for k in (1, 2, 7, 30):
        mean, std = estimator._posterior(walk[None, :k])  # the filters' own sigma, before calibration
        assert np.abs(out[k - 1].mean - mean[0]).max() < 1e-9
        assert np.abs(out[k - 1].sigma - std[0]).max() < 1e-9


def test_a_whole_walk_streams_finite_estimates_with_bounded_weights_and_follows_the_ground(streaming, splits):
    estimator, walk = streaming
    streamer = estimator.stream("stateful")
    streamer.reset()
    estimates, lowest = [], []
    for sample in walk:
        estimates.append(streamer.update(sample))
        lowest.append(streamer.log_weight.min())
    mean = np.array([e.mean for e in estimates])
    std = np.array([e.sigma for e in estimates])
    assert mean.shape == std.shape == (len(walk), 2) and np.isfinite(mean).all()
    assert np.isfinite(std).all() and (std > 0).all()
    # Forgetting bounds the log-weights (without it they part by the walk's whole evidence).
    assert len(streamer.log_weight) == 3 and max(lowest) <= 0.0 and min(lowest) > -50
    # It tracks the terrain through the walk's segment changes: its error sigma is the window
    # filter's (~0.3 slope, ~0.75 kp here), far below the mean's ~1.
    error = mean - splits.test.targets[: len(walk)]
    assert error.std(axis=0)[0] < 0.6 and error.std(axis=0)[1] < 0.9, error.std(axis=0)
    streamer.reset()
    again = [streamer.update(sample) for sample in walk[:20]]
    assert all(np.array_equal(a.mean, b.mean) and np.array_equal(a.sigma, b.sigma) for a, b in zip(again, estimates))


def test_the_calibrated_sigma_streams_as_predict_gives_it(streaming):
    """predict's sigma is the calibration of the posterior; the stateful stream applies the same
    calibration to its own posterior (equal to the window filter's without forgetting)."""
    import math

    from walkbench.estimators.ekf_stream import EKFStreamer
    from walkbench.estimators.stream import SigmaStreamer
    from walkbench.estimators.uncertainty import SigmaModel

    estimator, walk = streaming
    assert isinstance(estimator.sigma_, SigmaModel)
    mean, posterior = estimator._posterior(walk[None, :30])
    assert np.array_equal(estimator.predict(walk[None, :30], return_std=True)[1], estimator.sigma_(mean, posterior))
    streamer = SigmaStreamer(EKFStreamer(estimator, estimator.input_shape_, weight_memory=math.inf), estimator.sigma_)
    streamer.reset()
    out = [streamer.update(sample) for sample in walk[:30]]
    for k in (1, 7, 30):
        _, std = estimator.predict(walk[None, :k], return_std=True)
        assert np.abs(out[k - 1].sigma - std[0]).max() < 1e-9
    assert isinstance(estimator.stream("stateful"), SigmaStreamer)


@pytest.mark.parametrize("name", sorted(PARAM_BOUNDS))
def test_the_filter_fits_at_both_ends_of_each_range_and_refuses_beyond(splits, name):
    lo, hi, _ = PARAM_BOUNDS[name]
    windows = splits.test.evenly_spaced(10).X
    for value in (lo, hi):
        mean, std = EKF(**EKF.test_params(), **{name: value}).fit(splits.train).predict(windows, return_std=True)
        assert np.isfinite(mean).all() and np.isfinite(std).all() and (std > 0).all(), (name, value)
    for value in (lo / 10, hi * 10):
        with pytest.raises(InvalidParameter, match=name):
            EKF.validate_params({name: value})
