"""The thesis's network: parameter counts (section 5.2-5.4) and the training protocol's pieces."""

import pytest

from walkbench.estimators._torch import RecurrentNet, count_parameters
from walkbench.estimators.lstm import LSTM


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


@pytest.mark.parametrize("name", ["lstm", "gru", "mlp", "tcn"])
def test_a_network_predicts_a_window_the_same_wherever_it_lies_in_memory(name):
    """On AVX2 a GEMM's last bits depend on where its operand starts: a window sliced out of a walk
    starts at any multiple of 4 bytes. The torch estimators copy their input into memory of their
    own, so one window gives one estimate at every address (what makes exact streaming, one window
    at a time, ``predict`` bit for bit)."""
    import numpy as np

    from walkbench.check import make_data
    from walkbench.estimators import registry

    cls = registry.load(name)
    train, val = make_data(window=30)
    model = cls(**cls.test_params()).fit(train, val)
    for k in range(0, 64, 8):
        window = np.ascontiguousarray(val.X[k : k + 1], dtype=np.float32)
        first = model.predict(window)
        raw = np.zeros(window.size + 16, dtype=np.float32)
        for offset in range(16):  # every 4-byte offset within a 64-byte line
            moved = raw[offset : offset + window.size].reshape(window.shape)
            moved[:] = window
            np.testing.assert_array_equal(model.predict(moved), first, err_msg=f"window {k}, offset {4 * offset} B")
