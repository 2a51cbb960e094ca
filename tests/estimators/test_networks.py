"""The thesis's network: parameter counts (section 5.2-5.4) and the training protocol's pieces."""

import pytest

from estimators._torch import RecurrentNet, count_parameters
from estimators.lstm import LSTM


@pytest.mark.parametrize(
    "width, targets, pytorch, keras",
    [
        (128, 2, 254_978, 253_954),  # shared network, section 5.2.1
        (128, 1, 238_337, 237_313),  # a separate network, section 5.3
        (64, 2, 70_146, 69_634),  # half width, section 5.4
    ],
)
def test_parameter_counts_match_the_thesis(width, targets, pytorch, keras):
    net = RecurrentNet("lstm", 45, width, targets, dropout=0.2)
    assert count_parameters(net) == pytorch
    # PyTorch keeps a second bias vector a gate: 4 * width more per layer than Keras counts.
    assert count_parameters(net) - 2 * 4 * width == keras


def test_defaults_follow_the_thesis_protocol():
    params = LSTM().get_params()
    assert params["width"] == 128 and params["batch_size"] == 32 and params["batches_per_epoch"] == 530
    assert params["epochs"] == 40 and params["patience"] == 10 and params["lr"] == 1e-3
    assert params["dropout"] == 0.2
