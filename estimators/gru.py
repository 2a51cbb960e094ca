"""The thesis's architecture with GRU cells in place of the LSTM's."""

from __future__ import annotations

from ._torch import RecurrentNet, TorchEstimator


class GRU(TorchEstimator):
    """GRU(width) -> GRU(width) -> per target Dense(width, ReLU) -> linear; trained as the LSTM."""

    name = "gru"

    def _build(self, window, n_features, n_targets):
        return RecurrentNet("gru", n_features, self.width, n_targets, self.dropout)
