"""Training-time augmentation: off by default and then bit-identical, seeded, training batches only,
and never the held-out dead sensor."""

import numpy as np
import pytest

from walkbench.check import make_data
from walkbench.estimators import augment
from walkbench.estimators.augment import Augmentation, Augmenter, sensor_groups
from walkbench.estimators.mlp import MLP
from walkbench.estimators.params import InvalidParameter

SMALL = {"width": 8, "epochs": 2, "patience": 2, "batches_per_epoch": 4, "val_windows": 64, "device": "cpu"}


def _weights(model) -> list[np.ndarray]:
    return [v.detach().numpy().copy() for v in model.module_.state_dict().values()]


def test_augmentation_is_off_by_default_and_a_fit_with_every_option_zero_is_bit_identical():
    train, val = make_data(5)
    assert not MLP().augmentation.active
    plain = MLP(**SMALL).fit(train, val)
    zeros = MLP(**SMALL, aug_dropout=0.0, aug_noise=0.0, aug_drift=0.0).fit(train, val)
    assert all(np.array_equal(a, b) for a, b in zip(_weights(plain), _weights(zeros)))
    assert plain.history_["val_loss"] == zeros.history_["val_loss"]
    x = train.X[np.arange(4)]
    assert Augmenter(Augmentation(), train, seed=0)(x) is x  # nothing copied, nothing drawn


def test_an_augmented_fit_is_seeded_and_differs_from_the_plain_one():
    train, val = make_data(5)
    options = {"aug_dropout": 0.3, "aug_noise": 0.1, "aug_drift": 0.05}
    a = MLP(**SMALL, **options).fit(train, val)
    b = MLP(**SMALL, **options).fit(train, val)
    plain = MLP(**SMALL).fit(train, val)
    assert all(np.array_equal(x, y) for x, y in zip(_weights(a), _weights(b)))
    assert not all(np.array_equal(x, y) for x, y in zip(_weights(a), _weights(plain)))


def test_augmentation_touches_training_batches_only(monkeypatch):
    train, val = make_data(5)
    calls: list[tuple] = []
    original = Augmenter.__call__

    def recording(self, x):
        calls.append(x.shape)
        return original(self, x)

    monkeypatch.setattr(Augmenter, "__call__", recording)
    model = MLP(**SMALL, batch_size=16, aug_noise=0.5).fit(train, val)
    epochs = len(model.history_["val_loss"])
    assert calls == [(16, 5, train.n_features)] * (SMALL["batches_per_epoch"] * epochs)
    calls.clear()
    model.predict(val.X)
    assert calls == []  # validation, calibration and prediction read the windows as they are


def _zero_reading(train) -> np.ndarray:
    """What each feature reads, z-scored, where its sensor reads 0 in its physical unit."""
    return ((0.0 - train.feature_mean) / train.feature_std).astype(np.float32)


def _reads_zero(a: np.ndarray, zero: np.ndarray, columns) -> np.ndarray:
    """Per window of ``a``: whether every sample of ``columns`` reads ``zero`` (0 N, z-scored)."""
    return (a[..., columns] == zero[columns]).all(axis=(1, 2))


def _force_columns(schema: list[dict], foot: str) -> list[int]:
    return [i for i, f in enumerate(schema) if f["name"].startswith(f"{foot}_foot_force")]


def test_a_dead_group_reads_zero_in_physical_units_and_the_right_foot_is_never_dead_alone():
    train, _ = make_data(5)
    groups, held = sensor_groups(train.schema)
    names = [f["name"] for f in train.schema]
    right, left = _force_columns(train.schema, "r"), _force_columns(train.schema, "l")
    assert held is not None
    heel, toe = (groups[k].tolist() for k in held)
    assert sorted(heel + toe) == right and len(heel) == augment.TOE_START
    assert any({names[i] for i in g} == {f"l_foot_force{k}" for k in range(11)} for g in groups)
    x = train.X[np.arange(len(train.X))]
    zero = _zero_reading(train)
    dead = Augmenter(Augmentation(dropout=1.0), train, seed=3)(x)  # every group, and every force at once
    assert np.array_equal(dead, np.broadcast_to(zero, dead.shape))

    # A foot in the air reads 0 N, as a dead one does: judged in the windows where every half loads.
    loaded = ~_reads_zero(x, zero, heel) & ~_reads_zero(x, zero, toe) & ~_reads_zero(x, zero, left)
    half = Augmenter(Augmentation(dropout=0.5), train, seed=3)(x)
    heel_dead, toe_dead, left_dead = (_reads_zero(half, zero, c)[loaded] for c in (heel, toe, left))
    right_dead = heel_dead & toe_dead
    assert loaded.sum() >= 40 and right_dead.any()  # the forces die all together in some windows
    assert (left_dead[right_dead]).all()  # the right foot's only ever with the left foot's
    alone = heel_dead ^ toe_dead
    assert 0 < (heel_dead & alone).sum() < alone.sum()  # which half lives is drawn


@pytest.mark.parametrize("kind, other", [("forces", "state"), ("state", "forces")])
def test_aug_groups_kills_only_the_sensors_of_its_kind(kind, other):
    train, _ = make_data(5)
    x = train.X[np.arange(len(train.X))]
    zero = _zero_reading(train)
    mine = [i for i, f in enumerate(train.schema) if f["group"] == kind]
    theirs = [i for i, f in enumerate(train.schema) if f["group"] == other]
    dead = Augmenter(Augmentation(dropout=1.0, groups=kind), train, seed=3)(x)
    assert np.array_equal(dead[..., mine], np.broadcast_to(zero[mine], dead[..., mine].shape))
    assert np.array_equal(dead[..., theirs], x[..., theirs])  # the other kind reads as it did
    if kind == "forces":  # the right foot is still never dead alone: the left foot dies with it
        half = Augmenter(Augmentation(dropout=0.5, groups=kind), train, seed=3)(x)
        right, left = _force_columns(train.schema, "r"), _force_columns(train.schema, "l")
        # Judged where each half of the right foot and the left foot loads somewhere in the window.
        heel, toe = right[: augment.TOE_START], right[augment.TOE_START :]
        loaded = ~_reads_zero(x, zero, heel) & ~_reads_zero(x, zero, toe) & ~_reads_zero(x, zero, left)
        right_whole = loaded & _reads_zero(half, zero, right)
        assert right_whole.any()
        assert _reads_zero(half, zero, left)[right_whole].all()


def test_drift_is_a_gain_on_the_physical_reading_and_noise_a_fraction_of_sigma():
    train, _ = make_data(5)
    x = train.X[np.arange(100)]
    noisy = Augmenter(Augmentation(noise=0.2), train, seed=1)(x)
    assert np.std(noisy - x) == pytest.approx(0.2, rel=0.05)
    drifted = Augmenter(Augmentation(drift=0.1), train, seed=1)(x)
    physical = x[:, :, 0] * train.feature_std[0] + train.feature_mean[0]  # the torso's forward velocity
    back = drifted[:, :, 0] * train.feature_std[0] + train.feature_mean[0]
    # One gain and one bias a window: back = gain * physical + bias * σ at every step of it.
    gain = (back[:, -1] - back[:, 0]) / (physical[:, -1] - physical[:, 0])
    bias = back - gain[:, None] * physical
    assert np.allclose(bias, bias[:, :1], atol=1e-3 * train.feature_std[0])
    assert 0.05 < np.std(gain) < 0.2 and abs(np.mean(gain) - 1.0) < 0.05


@pytest.mark.parametrize(
    "name, value", [("aug_dropout", 1.5), ("aug_noise", -0.1), ("aug_drift", "a lot"), ("aug_groups", "feet")]
)
def test_a_bad_augmentation_value_is_refused_before_any_work(name, value):
    with pytest.raises(InvalidParameter, match=name):
        MLP.validate_params({name: value})
    assert name in augment.CHECKS
