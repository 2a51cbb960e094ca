"""A feed-forward net on the flattened window (many-to-one: it predicts the last step only)."""

from __future__ import annotations

from torch import nn

from ._torch import TorchEstimator, WindowMLP


class MLP(TorchEstimator):
    """Flatten(window x features) -> Dense(width, ReLU) -> Dense(width, ReLU) -> one linear unit per target.

    Trained on the last step's labels (a flat net has no per-step outputs); otherwise as the LSTM.
    """

    name = "mlp"
    many_to_many = False

    def _build(self, window: int, n_features: int, n_targets: int) -> nn.Module:
        return WindowMLP(window, n_features, self.width, n_targets, self.dropout)
