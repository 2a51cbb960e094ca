"""The input-novelty widening of sigma: off by default, zero on in-distribution windows, wide on a
dead sensor, fitted on validation windows only, kept by save and load, the same a sample at a time."""

import json

import numpy as np
import pytest

from walkbench.check import make_data
from walkbench.estimators import novelty
from walkbench.estimators.augment import sensor_groups
from walkbench.estimators.gru import GRU
from walkbench.estimators.mlp import MLP
from walkbench.estimators.stream import Estimate, SigmaStreamer

SMALL = {"width": 8, "epochs": 2, "patience": 2, "batches_per_epoch": 4, "val_windows": 64, "device": "cpu"}


@pytest.fixture(scope="module")
def widened():
    """A small MLP with the widening, and the data it was fitted on: windows of 30 samples (1 s, about
    a stride), so that every window of a healthy foot holds some stance."""
    train, val = make_data(30)
    return MLP(**SMALL, sigma_novelty=True).fit(train, val), train, val


def test_the_widening_is_off_by_default_and_leaves_an_in_distribution_sigma_to_the_bit(widened):
    model, train, val = widened
    plain = MLP(**SMALL).fit(train, val)
    assert MLP().sigma_novelty is False and plain.novelty_ is None and model.novelty_ is not None
    mean, sigma = plain.predict(val.X, return_std=True)
    wide_mean, wide = model.predict(val.X, return_std=True)
    assert np.array_equal(mean, wide_mean)  # the widening never moves the estimate
    # Each group's threshold is exceeded by 1 % / G of the validation windows (here, with few
    # windows, by one at most); below every group's threshold sigma is unchanged.
    terms = model.novelty_.terms(val.X)
    assert ((terms > 0).sum(axis=0) <= max(1, novelty.UNTOUCHED / terms.shape[1] * len(val))).all()
    quiet = (terms == 0).all(axis=1)
    assert quiet.mean() > 0.5 and np.array_equal(sigma[quiet], wide[quiet])
    assert (wide >= sigma).all()


def test_a_dead_sensor_group_widens_sigma_and_the_terms_name_that_group(widened):
    model, train, val = widened
    columns, _ = sensor_groups(train.schema)
    left = next(i for i, c in enumerate(columns) if train.schema[c[0]]["name"].startswith("l_foot_force"))
    X = np.asarray(val.X, dtype=np.float32)
    dead = X.copy()
    mean, std = np.asarray(train.feature_mean), np.asarray(train.feature_std)
    dead[:, :, columns[left]] = ((0.0 - mean) / std)[columns[left]]  # zero newtons, z-scored
    terms = model.novelty_.terms(dead)
    assert (terms[:, left] > 0).all() and np.median(terms[:, left]) > 5 * np.median(np.delete(terms, left, axis=1))
    # The fit found that a dead left foot costs this model accuracy; where a window is new enough, sigma grows.
    costly = model.novelty_.variance[:, left] > 0
    assert costly.any()
    grown = model.predict(dead, return_std=True)[1] > model.predict(X, return_std=True)[1]
    assert grown[:, costly].mean() > 0.9


def test_the_variance_fit_recovers_a_known_error_model():
    rng = np.random.default_rng(0)
    n = 20_000
    terms = np.zeros((n, 3))
    terms[: n // 2, 0] = rng.uniform(0.5, 2.0, n // 2)  # group 0 adds 2 units of variance per unit term
    terms[n // 2 :, 1] = rng.uniform(0.5, 2.0, n // 2)  # group 1 reads odd but costs nothing
    base = np.full(n, 0.25)
    error = rng.normal(0.0, np.sqrt(base + 2.0 * terms[:, 0]))
    v = novelty._fit_variance(error**2, base, terms)
    assert v[0] == pytest.approx(2.0, rel=0.05) and v[1] < 0.02 and v[2] == 0.0
    # The same errors in other units: the fit scales with them.
    tiny = novelty._fit_variance(1e-6 * error**2, 1e-6 * base, terms)
    assert np.allclose(tiny, 1e-6 * v, rtol=1e-3, atol=1e-9)
    with pytest.raises(ValueError, match="finite"):
        novelty._fit_variance(np.full(n, np.nan), base, terms)


def test_each_faulty_window_has_one_sensor_group_changed_never_the_right_foot_whole():
    train, val = make_data(5)
    columns, halves = sensor_groups(train.schema)
    X = np.asarray(val.X, dtype=np.float32)
    faulty = novelty.one_fault_each(X, train, columns, np.random.default_rng(1))
    assert faulty.shape == X.shape and not np.shares_memory(faulty, X)
    right = np.concatenate([columns[h] for h in halves])
    for before, after in zip(X, faulty):
        changed = np.flatnonzero((before != after).any(axis=0))
        touched = [g for g, c in enumerate(columns) if np.isin(changed, c).any()]
        assert len(touched) <= 1 and not np.isin(right, changed).all()
        if touched:
            assert np.isin(changed, columns[touched[0]]).all()


def test_each_doubly_faulty_window_has_two_sensor_groups_changed_never_the_right_foot_whole():
    train, val = make_data(5)
    columns, halves = sensor_groups(train.schema)
    assert halves is not None
    X = np.asarray(val.X, dtype=np.float32)
    rng = np.random.default_rng(2)
    faulty = novelty.two_faults_each(X, train, columns, halves, rng)
    assert faulty.shape == X.shape and not np.shares_memory(faulty, X)
    right = np.concatenate([columns[h] for h in halves])
    counts = []
    for before, after in zip(X, faulty):
        changed = np.flatnonzero((before != after).any(axis=0))
        counts.append(sum(np.isin(changed, c).any() for c in columns))
        assert not np.isin(right, changed).all()
    # At most two groups a window; fewer only where a fault left a group as it read (a dead sensor's
    # columns that already read zero, a foot in the air): most windows show both.
    assert max(counts) == 2 and np.mean(np.equal(counts, 2)) > 0.5


def test_the_novelty_model_is_saved_and_loaded_and_a_damaged_one_refused(widened, tmp_path):
    model, _, val = widened
    folder = model.save(tmp_path / "model")
    loaded = MLP.load(folder)
    assert np.array_equal(loaded.predict(val.X, return_std=True)[1], model.predict(val.X, return_std=True)[1])
    doc = json.loads((folder / "estimator.json").read_text())
    doc["novelty"]["variance"][0][0] = -1.0
    (folder / "estimator.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="novelty holds .* a variance < 0"):
        MLP.load(folder)
    good = model.novelty_.to_document()
    for key, value, needle in [
        ("variance", [[0.0]], "novelty does not fit a model"),
        ("threshold", [good["threshold"]], "novelty does not fit a model"),
        ("threshold", 1.0, "novelty does not fit a model"),
        ("group_of", [g + 0.5 for g in good["group_of"]], "group_of must be whole numbers"),
        ("n_windows", -1, "n_windows must be a whole number"),
        ("loc", "many", "novelty is not a novelty model"),
    ]:
        doc["novelty"] = {**good, key: value}
        (folder / "estimator.json").write_text(json.dumps(doc))
        with pytest.raises(ValueError, match=needle):
            MLP.load(folder)


def test_a_refit_without_the_option_keeps_no_widening_of_the_earlier_fit(widened):
    model, train, val = widened
    refit = MLP(**SMALL, sigma_novelty=True).fit(train, val)
    assert refit.novelty_ is not None
    refit.set_params(sigma_novelty=False).fit(train, val)
    assert refit.novelty_ is None


class _Fixed:
    """An inner streamer whose estimate is always the same: the widening alone changes sigma."""

    mode = "stateful"

    def reset(self):
        pass

    def update(self, sample):
        return Estimate(np.zeros(2), None)


def test_a_streamer_widens_a_full_window_as_predict_does_and_not_before(widened):
    model, _, val = widened
    window = model.input_shape_.window
    streamer = SigmaStreamer(_Fixed(), model.sigma_, model.novelty_, window=window)
    samples = np.asarray(val.features[:40], dtype=np.float32)
    samples[10:, :3] = 5.0  # a group reads constant and far off from the 11th sample on
    out = [streamer.update(x).sigma for x in samples]
    calibrated = model.sigma_.one(np.zeros(2))
    assert all(np.array_equal(s, calibrated) for s in out[: window - 1])  # no full window yet
    # From the window's own summary (the batch path), not the streamer's running sums.
    for i in range(window - 1, len(samples)):
        terms = model.novelty_.terms(samples[i - window + 1 : i + 1][None])[0]
        assert np.allclose(out[i] ** 2, calibrated**2 + model.novelty_.variance @ terms, rtol=1e-9)
    assert (out[-1] >= calibrated).all() and (out[-1] > calibrated).any()
    streamer.reset()
    assert np.array_equal(streamer.update(samples[0]).sigma, calibrated)  # the window starts again


def test_every_streaming_mode_widens_as_predict_does_on_the_same_window():
    train, val = make_data(30)
    model = GRU(**SMALL, sigma_novelty=True).fit(train, val)
    samples = np.asarray(val.features[:60], dtype=np.float32)
    costly = int(model.novelty_.variance.max(axis=0).argmax())  # the group whose fault costs most
    samples[20:, model.novelty_.group_of == costly] = 5.0  # reads constant and far off
    windows = np.stack([samples[i - 29 : i + 1] for i in range(29, 60)])
    mean, sigma = model.predict(windows, return_std=True)
    # exact: predict on each window (one at a time, as the streamer does: to the bit)
    exact = model.stream("exact")
    streamed = [exact.update(x) for x in samples][29:]
    one_by_one = np.concatenate([model.predict(w[None], return_std=True)[1] for w in windows])
    assert np.array_equal(np.array([e.sigma for e in streamed]), one_by_one)
    assert np.allclose(one_by_one, sigma, rtol=1e-5)
    # stateful: its own estimate, so its own calibrated sigma; the variance the widening adds is predict's
    stateful = model.stream("stateful")
    assert isinstance(stateful, SigmaStreamer) and stateful.novelty is model.novelty_
    estimates = [stateful.update(x) for x in samples][29:]
    means = np.array([e.mean for e in estimates])
    added = np.array([e.sigma for e in estimates]) ** 2 - model.sigma_(means) ** 2
    assert np.allclose(added, sigma**2 - model.sigma_(mean) ** 2, rtol=1e-6, atol=1e-12)
    assert (added[-1] > 0).any()


def test_a_streamer_without_the_window_it_was_fitted_on_is_refused(widened):
    model, _, _ = widened
    with pytest.raises(ValueError, match="needs the window it was fitted on"):
        SigmaStreamer(_Fixed(), model.sigma_, model.novelty_)


def test_a_running_summary_is_the_window_summary_of_the_last_samples_however_long_the_stream():
    rng = np.random.default_rng(3)
    window, n = 30, novelty.RESUM_WINDOWS * 30 + 45  # past the running sums' fresh summation
    samples = (rng.normal(0.0, 1.0, (n, 4)) * [1.0, 1e-3, 10.0, 0.0] + [0.0, 2.0, -5.0, 1.5]).astype(np.float32)
    running = novelty.RunningSummary(window, 4)
    for i, x in enumerate(samples):
        running.push(x)
        assert running.full == (i >= window - 1)
        if i in (window - 1, window + 7, n - 50, n - 1):
            expected = novelty.window_summary(samples[i - window + 1 : i + 1][None])[0]
            assert np.allclose(running.summary(), expected, rtol=1e-9, atol=1e-9)
    running.reset()
    assert not running.full
