"""A temporal convolutional history encoder, as legged-robot policies use to infer terrain and dynamics.

In the style of the adaptation modules of RMA and HORA: each sample of the window is embedded by a
small MLP, a stack of 1-D convolutions over time (the first strided) compresses the embedded
history, and the flattened result feeds one linear head per target. It is many-to-one, trained on
the last step's labels like the windowed MLP, with the same protocol as the other networks.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from ._torch import TorchEstimator
from .base import spec_value

#: The convolutions over time: (kernel, stride) each, ``width`` channels in and out.
LAYERS: tuple[tuple[int, int], ...] = ((5, 2), (3, 1), (3, 1))


def receptive_field(layers: tuple[tuple[int, int], ...] = LAYERS) -> int:
    """Samples one output step of the stack sees; also the shortest window the stack takes."""
    field, jump = 1, 1
    for kernel, stride in layers:
        field += (kernel - 1) * jump
        jump *= stride
    return field


def output_length(window: int, layers: tuple[tuple[int, int], ...] = LAYERS) -> int:
    """Time steps left after the stack (no padding): at least 1 for ``window >= receptive_field()``."""
    length = window
    for kernel, stride in layers:
        length = (length - kernel) // stride + 1
    return length


class TemporalConvNet(nn.Module):
    """Per-step MLP(features -> width -> width) -> convolutions over time -> flatten -> Dense(width, ReLU)
    -> one linear unit per target."""

    def __init__(self, window: int, n_features: int, width: int, n_targets: int, dropout: float):
        super().__init__()
        self.embed = nn.Sequential(
            nn.Linear(n_features, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU(), nn.Dropout(dropout)
        )
        convs: list[nn.Module] = []
        for kernel, stride in LAYERS:
            convs += [nn.Conv1d(width, width, kernel, stride=stride), nn.ReLU()]
        self.convs = nn.Sequential(*convs)
        self.latent = nn.Sequential(
            nn.Flatten(), nn.Linear(width * output_length(window), width), nn.ReLU(), nn.Dropout(dropout)
        )
        self.heads = nn.ModuleList(nn.Linear(width, 1) for _ in range(n_targets))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, window, features) -> (batch, targets): the last step only."""
        hidden = self.embed(x).transpose(1, 2)  # (batch, width, window): channels first for Conv1d
        latent = self.latent(self.convs(hidden))
        return torch.cat([head(latent) for head in self.heads], dim=-1)


class TCN(TorchEstimator):
    """The temporal convolutional encoder; declines windows shorter than its receptive field."""

    name = "tcn"
    many_to_many = False

    def skip(self, spec: Any) -> tuple[bool, str | None]:
        skipped, reason = super().skip(spec)
        if skipped:
            return skipped, reason
        window = spec_value(spec, "window")
        if window is not None and window < receptive_field():
            return True, f"its convolutions see {receptive_field()} samples; window {window} is shorter"
        return False, None

    def _build(self, window: int, n_features: int, n_targets: int) -> nn.Module:
        return TemporalConvNet(window, n_features, self.width, n_targets, self.dropout)
