"""The recurrent nets' ``stateful`` mode: one numpy step a sample equals torch over the whole walk."""

import numpy as np
import pytest
import torch

from walkbench.check import make_data
from walkbench.estimators._torch import RecurrentNet
from walkbench.estimators.base import fit_estimator
from walkbench.estimators.gru import GRU
from walkbench.estimators.lstm import LSTM
from walkbench.estimators.recurrent_stream import RecurrentStreamer


def _many_to_many(module, walk: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return module(torch.from_numpy(walk)[None])[0].numpy()


def _streamed(streamer, walk: np.ndarray) -> np.ndarray:
    return np.array([streamer.update(sample).mean for sample in walk])


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_a_step_a_sample_equals_the_module_over_the_whole_walk(cell):
    """At the thesis's width, 600 samples (20 s): the carried state drifts by float32 rounding only."""
    torch.manual_seed(1)
    module = RecurrentNet(cell, 45, 128, 2, dropout=0.2).eval()
    walk = np.random.default_rng(2).normal(size=(600, 45)).astype(np.float32)
    streamer = RecurrentStreamer(module, cell)
    streamer.reset()
    out = _streamed(streamer, walk)
    reference = _many_to_many(module, walk)
    assert out.shape == reference.shape == (600, 2)
    assert np.abs(out - reference).max() < 1e-5
    # Not the same as a fresh start at each sample: the state is carried.
    assert np.abs(out[-1] - _many_to_many(module, walk[-5:])[-1]).max() > 1e-3


@pytest.mark.parametrize("cls", [LSTM, GRU])
def test_a_fitted_net_streams_its_walks_from_zero_state_after_reset(cls):
    train, val = make_data(window=3)
    estimator = fit_estimator(cls(**cls.test_params()), train, val)
    assert estimator.stream_modes == ("exact", "stateful")
    streamer = estimator.stream("stateful")
    assert streamer.mode == "stateful"
    starts = train.walk_starts
    for first, last in zip(starts[:-1], starts[1:]):
        walk = train.features[first:last]
        streamer.reset()
        out = _streamed(streamer, walk)
        assert np.abs(out - _many_to_many(estimator.module_, walk)).max() < 1e-5
    # reset starts over: a second pass over the last walk gives the same numbers.
    streamer.reset()
    assert np.array_equal(_streamed(streamer, walk), out)
    # Its sigma is predict's calibration of its mean, a sample at a time.
    streamer.reset()
    first = streamer.update(walk[0])
    assert np.array_equal(first.sigma, estimator.sigma_(first.mean[None])[0]) and (first.sigma > 0).all()
    with pytest.raises(ValueError, match="features"):
        streamer.update(walk[0][:-1])


def test_the_mlp_has_no_stateful_mode():
    from walkbench.estimators.mlp import MLP

    train, val = make_data(window=3)
    estimator = fit_estimator(MLP(**MLP.test_params()), train, val)
    with pytest.raises(ValueError, match="no 'stateful' mode"):
        estimator.stream("stateful")
