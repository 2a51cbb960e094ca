"""The thesis's estimator (sections 4.2, 5.2.1): two LSTM layers and one head per target."""

from __future__ import annotations

from torch import nn

from ._torch import RecurrentNet, TorchEstimator
from .recurrent_stream import RecurrentStreamer


class LSTM(TorchEstimator):
    """LSTM(width) -> LSTM(width) -> per target Dense(width, ReLU) -> linear; dropout on the LSTM inputs.

    At width 128 with both targets PyTorch counts 254,978 parameters; the thesis (Keras, one bias
    vector a gate) counts 253,954 -- PyTorch keeps a second bias vector, 4 * width more a layer.
    """

    name = "lstm"
    stream_modes = ("exact", "stateful")

    def _build(self, window: int, n_features: int, n_targets: int) -> nn.Module:
        return RecurrentNet("lstm", n_features, self.width, n_targets, self.dropout)

    def _stream(self, mode: str) -> RecurrentStreamer:
        """``stateful``: one LSTM step a sample, the hidden state carried (``recurrent_stream``)."""
        return RecurrentStreamer(self.module_, "lstm")
