"""Window sets: views into walks, never crossing one, sampled and subset correctly."""

import numpy as np
import pytest

from walkbench.estimators.windows import WindowSet, as_array, n_windows, valid_ends


def _set(window=4, lengths=(10, 3, 7)):
    walk_starts = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    n = walk_starts[-1]
    features = np.column_stack([np.arange(n), np.repeat(np.arange(len(lengths)), lengths)]).astype(np.float32)
    targets = np.arange(n, dtype=np.float32)[:, None]
    return WindowSet(
        features,
        targets,
        walk_starts,
        window,
        schema=[{"name": "i"}, {"name": "walk"}],
        target_names=["t"],
        feature_mean=np.zeros(2),
        feature_std=np.ones(2),
        target_mean=np.zeros(1),
        target_std=np.ones(1),
    )


def test_no_window_crosses_a_walk():
    s = _set()
    assert len(s) == (10 - 3) + 0 + (7 - 3)  # the 3-sample walk is shorter than a window
    windows = np.asarray(s.X)
    assert windows.shape == (len(s), 4, 2)
    assert np.all(windows[:, :, 1] == windows[:, :1, 1])  # one walk per window
    assert np.all(np.diff(windows[:, :, 0], axis=1) == 1)  # consecutive samples


def test_views_index_lazily_and_labels_align():
    s = _set()
    assert s.X[0].shape == (4, 2)
    assert s.X[np.array([0, 5])].shape == (2, 4, 2)
    assert np.array_equal(s.y[:, 0], s.X[np.arange(len(s))][:, -1, 0])
    assert np.array_equal(np.asarray(s.y_seq)[..., 0], np.asarray(s.X)[..., 0])


def test_sampling_subsets_and_window_one():
    s = _set()
    rng = np.random.default_rng(0)
    index = s.sample(rng, 1000)
    assert index.min() >= 0 and index.max() < len(s)
    assert len(s.evenly_spaced(3)) == 3 and len(s.evenly_spaced(100)) == len(s)
    one = s.with_window(1)
    assert len(one) == 20 and one.X.shape == (20, 1, 2)
    with pytest.raises(ValueError):
        s.with_window(0)


def test_helpers_accept_arrays_and_single_windows():
    assert as_array(np.zeros((4, 2))).shape == (1, 4, 2)
    assert n_windows(np.zeros((4, 2))) == 1 and n_windows(np.zeros((5, 4, 2))) == 5
    with pytest.raises(ValueError):
        as_array(np.zeros(3))
    assert valid_ends(np.array([0, 2]), 5).size == 0
