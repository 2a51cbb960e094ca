"""The thesis's architecture with GRU cells in place of the LSTM's."""

from __future__ import annotations

from torch import nn

from ._torch import RecurrentNet, TorchEstimator
from .recurrent_stream import RecurrentStreamer


class GRU(TorchEstimator):
    """GRU(width) -> GRU(width) -> per target Dense(width, ReLU) -> linear; trained as the LSTM."""

    name = "gru"
    stream_modes = ("exact", "stateful")

    def _build(self, window: int, n_features: int, n_targets: int) -> nn.Module:
        return RecurrentNet("gru", n_features, self.width, n_targets, self.dropout)

    def _stream(self, mode: str) -> RecurrentStreamer:
        """``stateful``: one GRU step a sample, the hidden state carried (``walkbench.estimators.recurrent_stream``)."""
        return RecurrentStreamer(self.module_, "gru")
