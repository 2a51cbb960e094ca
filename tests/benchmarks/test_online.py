"""Online metrics: detection delays and sigma since a boundary on hand-made step signals, and the
selected model streamed in every mode it lists (a fake estimator with a stateful mode)."""

import math

import numpy as np
import pytest

from walkbench.estimators.base import BaseEstimator
from walkbench.estimators.stream import Estimate, InputShape
from walkbench.estimators.windows import WindowSet, as_array
from walkbench.harness import online, online_measure
from walkbench.harness.records import OnlineResult, RunResult

RATE = 10.0  # Hz: samples 0.1 s apart keep the expected delays exact


def _walk(segments: list[tuple[int, float]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, segment, label)`` of one walk from (samples, label) per segment."""
    segment = np.concatenate([np.full(n, k) for k, (n, _) in enumerate(segments)])
    label = np.concatenate([np.full(n, value) for n, value in segments])
    return np.arange(len(segment)) / RATE, segment, label


def test_a_step_followed_after_a_lag_is_detected_after_that_lag():
    t, segment, label = _walk([(20, 0.0), (30, 1.0)])
    estimate = label.copy()
    estimate[20:27] = 0.0  # 7 samples late: 0.7 s
    delays = online.detection_delays(t, estimate, label, segment, np.array([0, 50]))
    assert delays.median == pytest.approx(0.7)
    assert (delays.censored, delays.n_boundaries, delays.n_left_out) == (0, 1, 0)


def test_an_estimate_within_a_quarter_of_the_jump_counts_as_settled_and_a_blip_restarts_the_hold():
    t, segment, label = _walk([(20, 0.0), (40, 2.0)])
    estimate = np.full_like(label, 0.0)
    estimate[22:] = 1.6  # within 0.25 * 2 of 2.0 from 0.2 s on ...
    estimate[25] = 1.0  # ... but not at 0.5 s: the 0.5 s hold starts again at 0.6 s
    delays = online.detection_delays(t, estimate, label, segment, np.array([0, 60]))
    assert delays.median == pytest.approx(0.6)


def test_one_that_never_settles_is_censored_at_the_next_boundary_and_nan_is_never_within():
    t, segment, label = _walk([(10, 0.0), (12, 1.0), (20, -1.0)])
    estimate = np.full_like(label, np.nan)
    estimate[22:] = -1.0  # the second boundary (at sample 22) is met at once
    delays = online.detection_delays(t, estimate, label, segment, np.array([0, 42]))
    assert (delays.n_boundaries, delays.censored) == (2, 1)
    assert delays.median == pytest.approx((1.2 + 0.0) / 2)  # 12 samples to the next boundary, then 0
    assert delays.p90 == pytest.approx(np.percentile([1.2, 0.0], 90))


def test_small_jumps_are_left_out_and_walks_are_kept_apart():
    t1, s1, l1 = _walk([(10, 0.0), (10, 0.05), (10, 1.0)])
    t2, s2, l2 = _walk([(10, 5.0)])  # a walk of its own segment: its start is no boundary
    t, segment, label = np.concatenate([t1, t2]), np.concatenate([s1, s2]), np.concatenate([l1, l2])
    delays = online.detection_delays(t, label, label, segment, np.array([0, 30, 40]))
    assert (delays.n_boundaries, delays.n_left_out, delays.censored) == (1, 1, 0)
    assert delays.median == 0.0


def test_without_a_boundary_the_delays_are_none():
    t, segment, label = _walk([(20, 0.0)])
    delays = online.detection_delays(t, label, label, segment, np.array([0, 20]))
    assert delays.to_document() == {"median": None, "p90": None, "censored": 0, "n_boundaries": 0, "n_left_out": 0}


def test_the_hold_spans_half_a_second_from_its_first_sample_to_its_last():
    t, segment, label = _walk([(20, 0.0), (40, 1.0)])
    for within, detected in ((5, False), (6, True)):  # at 10 Hz, 0.5 s from first to last is 6 samples
        estimate = np.zeros_like(label)
        estimate[30 : 30 + within] = 1.0
        delays = online.detection_delays(t, estimate, label, segment, np.array([0, 60]))
        assert delays.censored == (0 if detected else 1)
        assert delays.median == pytest.approx(1.0 if detected else 4.0)


def test_at_30_hz_each_tenth_of_a_second_since_a_boundary_holds_three_samples():
    # Samples 66 or 67 physics steps of 0.5 ms apart, as the walk makes them.
    t = np.round(np.arange(1, 91) * 2000 / 30) * 0.0005
    segment = np.repeat([0, 1], [30, 60])
    since = online.time_since_boundary(t, segment, np.array([0, 90]))
    counts, _ = np.histogram(since[30:], online.SINCE_BOUNDARY_EDGES_S)
    assert counts[:20].tolist() == [3] * 20


def test_the_stance_label_s_boundaries_are_where_its_labels_change():
    # Hip segments change at 10 and 30; the stance foot's labels change earlier, at 6 and 25.
    hip_segment = np.repeat([0, 1, 2], [10, 20, 10])
    stance = np.stack([np.repeat([0.0, 1.0, -1.0], [6, 19, 15]), np.repeat([5.0, 6.0, 7.0], [6, 19, 15])], axis=1)
    segment = online.label_segments(stance)
    assert segment.tolist() == np.repeat([0, 1, 2], [6, 19, 15]).tolist()
    t = np.arange(40) / RATE
    for k in range(2):  # an estimate equal to the label settles at once on every boundary
        delays = online.detection_delays(t, stance[:, k], stance[:, k], segment, np.array([0, 40]))
        assert (delays.median, delays.censored, delays.n_boundaries, delays.n_left_out) == (0.0, 0, 2, 0)
    # Counted from the hip's boundaries instead, the same perfect estimate would look late or lost.
    wrong = online.detection_delays(t, stance[:, 0], stance[:, 0], hip_segment, np.array([0, 40]))
    assert (wrong.n_left_out, wrong.censored) == (1, 1)


def test_sigma_by_time_since_boundary_leaves_out_the_samples_before_a_walks_first_boundary():
    t, segment, _ = _walk([(10, 0.0), (10, 1.0)])
    since = online.time_since_boundary(t, segment, np.array([0, 20]))
    assert np.isnan(since[:10]).all()
    # Each sample at the middle of its period: the k-th after the boundary at (k + 1/2) / RATE.
    np.testing.assert_allclose(since[10:], (np.arange(10) + 0.5) / RATE, atol=1e-12)
    error = np.where(np.arange(20) % 2 == 0, 1.0, -1.0)  # +-1 in turn: sigma 1 in every bin of an even count
    error[:10] = 50.0  # before the first boundary: left out
    sigma = online.std_by_time_since_boundary(error, since, np.array([0.0, 0.2, 0.4, 2.0]))
    np.testing.assert_allclose(sigma, [1.0, 1.0, 1.0])


class _LastSample(BaseEstimator):
    """Estimates each target as the window's last sample's feature of the same index; its stateful
    mode does the same one sample at a time (so both modes agree wherever the window is full)."""

    name = "last-sample"
    stream_modes = ("exact", "stateful")

    def __init__(self, *, fail: bool = False, sigma: float = 0.0):
        self.fail = fail
        self.sigma = sigma  # its predictive sigma, the same everywhere; 0: it has none

    def predict(self, X, return_std=False):
        mean = as_array(X)[:, -1, : self.input_shape_.n_targets]
        if return_std:
            if not self.sigma:
                raise NotImplementedError
            return mean, np.full(mean.shape, self.sigma)
        return mean

    def _stream(self, mode):
        estimator = self

        class Stateful:
            mode = "stateful"

            def reset(self):
                if estimator.fail:
                    raise RuntimeError("no state to reset")

            def update(self, sample):
                mean = np.asarray(sample, np.float64)[: estimator.input_shape_.n_targets]
                return Estimate(mean, np.full(mean.shape, estimator.sigma) if estimator.sigma else None)

        return Stateful()


def _test_split(window: int = 3) -> WindowSet:
    """Two walks of 1.4 s and 1.5 s at RATE, each with one slope step; feature 0 is the label 0.3 s late."""
    parts = [_walk([(4, 0.0), (10, 1.0)]), _walk([(5, -1.0), (10, 1.0)])]
    t = np.concatenate([p[0] for p in parts])
    segment = np.concatenate([p[1] for p in parts])
    label = np.concatenate([p[2] for p in parts])
    lagged = np.concatenate([np.concatenate([np.full(3, p[2][0]), p[2][:-3]]) for p in parts])
    features = np.stack([lagged, np.zeros_like(lagged)], axis=1)
    return WindowSet(
        features=features,
        targets=label[:, None],
        walk_starts=np.array([0, 14, 29]),
        window=window,
        schema=[{"name": "a", "group": "state", "unit": ""}, {"name": "b", "group": "state", "unit": ""}],
        target_names=["slope"],
        feature_mean=np.zeros(2),
        feature_std=np.ones(2),
        target_mean=np.zeros(1),
        target_std=np.ones(1),
        meta={"t": t, "segment": segment, "episode": np.repeat([0, 1], [14, 15])},
    )


def _fitted(**params) -> _LastSample:
    estimator = _LastSample(**params)
    estimator.fitted_ = True
    estimator.input_shape_ = InputShape(3, 2, 1)
    return estimator


def test_exact_dense_estimates_are_predict_on_every_window_and_nan_before_the_window_fills():
    test = _test_split()
    dense, std = online_measure.dense_estimates(_fitted(), "exact", test)
    assert np.isnan(dense[[0, 1, 14, 15], 0]).all() and std is None
    np.testing.assert_array_equal(dense[test.ends, 0], test.features[test.ends, 0])
    stateful, std = online_measure.dense_estimates(_fitted(), "stateful", test)
    np.testing.assert_array_equal(stateful[:, 0], test.features[:, 0])  # it answers from the first sample
    assert std is None


@pytest.mark.parametrize("mode", ["exact", "stateful"])
def test_the_online_coverage_counts_the_estimates_within_1_96_sigma(mode, monkeypatch):
    """The estimate lags the label by 0.3 s: the error is the step (0, 1 or 2) for 9 samples after a
    boundary and 0 elsewhere; a sigma of 0.6 covers an error of 1 (<= 1.18) but not one of 2."""
    monkeypatch.setattr(online_measure, "TIMED_UPDATES", 6)
    test = _test_split()
    estimate, std = online_measure.dense_estimates(_fitted(sigma=0.6), mode, test)
    assert np.array_equal(np.isnan(std), np.isnan(estimate))  # a sigma wherever there is an estimate
    error = estimate[:, 0] - test.targets[:, 0]
    expected = np.mean(np.abs(error[np.isfinite(error)]) <= 1.96 * 0.6)
    assert 0 < expected < 1
    result = online_measure.measure(_fitted(sigma=0.6), test)
    assert result.by_mode[mode].coverage_95["slope"] == pytest.approx(expected)
    assert online_measure.measure(_fitted(), test).by_mode[mode].coverage_95 == {"slope": None}


def test_measure_reports_every_listed_mode_and_the_delays_of_a_known_lag(monkeypatch):
    monkeypatch.setattr(online_measure, "TIMED_UPDATES", 6)
    result = online_measure.measure(_fitted(), _test_split())
    assert result.modes == ("exact", "stateful")
    assert result.budget_us == pytest.approx(1e6 / 30)
    for mode in result.modes:
        part = result.by_mode[mode]
        assert part.detection_delay_s["slope"]["median"] == pytest.approx(0.3)  # the features' lag
        assert part.detection_delay_s["slope"]["n_boundaries"] == 2
        assert 0 < part.latency_us["p50"] <= part.latency_us["p99"]
        assert len(part.std_by_time_since_boundary["slope"]) == len(part.std_by_time_since_boundary["edges_s"]) - 1
        assert math.isfinite(part.std["slope"])
    document = result.to_document()
    assert document["modes"] == ["exact", "stateful"] and set(document["stateful"]) >= {"latency_us", "std"}
    assert OnlineResult.from_document(document) == result


def test_a_streamer_that_raises_leaves_online_null_with_a_reason_and_the_run_goes_on():
    from walkbench.harness.runner import _online

    result, notes = _online(_fitted(fail=True), _test_split(), "plugin estimator 'last-sample'", "hip")
    assert result is None
    assert "RuntimeError: no state to reset" in notes["online"]


def test_an_older_metrics_document_without_online_reads_back_with_none():
    document = {
        "spec": {"estimator": "mean"},
        "estimator": {"name": "mean"},
        "n_params": None,
        "trials": [],
        "selected_trial": 0,
        "n_test": 0,
    }
    assert RunResult.from_document(document).online is None
