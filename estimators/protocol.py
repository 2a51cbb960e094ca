"""The training protocol of the neural estimators: optimiser, learning-rate schedule, gradient clipping.

The default is the thesis's (sections 4.3.2, 5.1): RMSprop with Keras's defaults (learning rate
1e-3, rho 0.9, eps 1e-7), the learning rate constant, no clipping. The other choices are the usual
remedies for a validation loss that stops falling early and then rises:

- ``optimizer="adamw"``: Adam with decoupled weight decay (``weight_decay``; torch's betas and eps).
  With RMSprop, ``weight_decay`` is an L2 term added to the gradient, as torch's RMSprop takes it.
- ``schedule="cosine"``: the learning rate falls along a half cosine from ``lr`` to 0 over the
  ``epochs`` epochs a fit may last, stepped every batch; ``"plateau"``: it halves when the validation
  loss has not improved for ``PLATEAU_PATIENCE`` epochs, or for a third of the early-stopping
  patience when that is shorter (at least one epoch), so that it can act before the fit stops.
- ``clip > 0``: the gradient's global L2 norm is clipped to ``clip`` before every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

OPTIMIZERS = ("rmsprop", "adamw")
SCHEDULES = ("none", "cosine", "plateau")
#: Epochs without a better validation loss before ``plateau`` halves the learning rate.
PLATEAU_PATIENCE = 3
PLATEAU_FACTOR = 0.5


@dataclass(frozen=True)
class TrainingProtocol:
    """How the weights are updated; the defaults are the thesis's."""

    optimizer: str = "rmsprop"
    lr: float = 1e-3
    weight_decay: float = 0.0
    schedule: str = "none"
    clip: float = 0.0  # the gradient norm's bound; 0: no clipping


class Updater:
    """One optimiser and its schedule over one fit: ``step(loss)`` a batch, ``end_epoch(val_loss)`` an epoch."""

    def __init__(
        self,
        module: nn.Module,
        protocol: TrainingProtocol,
        *,
        epochs: int,
        batches_per_epoch: int,
        patience: int | None = None,
    ):
        self.protocol = protocol
        self.parameters = [p for p in module.parameters() if p.requires_grad]
        if protocol.optimizer == "rmsprop":
            self.optimizer: torch.optim.Optimizer = torch.optim.RMSprop(
                self.parameters, lr=protocol.lr, alpha=0.9, eps=1e-7, weight_decay=protocol.weight_decay
            )
        elif protocol.optimizer == "adamw":
            self.optimizer = torch.optim.AdamW(self.parameters, lr=protocol.lr, weight_decay=protocol.weight_decay)
        else:
            raise ValueError(f"unknown optimizer {protocol.optimizer!r}; known: {', '.join(OPTIMIZERS)}")
        self.per_batch: torch.optim.lr_scheduler.LRScheduler | None = None
        self.per_epoch: torch.optim.lr_scheduler.ReduceLROnPlateau | None = None
        if protocol.schedule == "cosine":
            self.per_batch = torch.optim.lr_scheduler.CosineAnnealingLR(
                self.optimizer, T_max=max(1, epochs * batches_per_epoch)
            )
        elif protocol.schedule == "plateau":
            waits = PLATEAU_PATIENCE if patience is None else max(1, min(PLATEAU_PATIENCE, patience // 3))
            self.per_epoch = torch.optim.lr_scheduler.ReduceLROnPlateau(
                self.optimizer, factor=PLATEAU_FACTOR, patience=waits
            )
        elif protocol.schedule != "none":
            raise ValueError(f"unknown schedule {protocol.schedule!r}; known: {', '.join(SCHEDULES)}")

    @property
    def lr(self) -> float:
        """The learning rate the next step will take."""
        return float(self.optimizer.param_groups[0]["lr"])

    def zero_grad(self) -> None:
        self.optimizer.zero_grad(set_to_none=True)

    def step(self) -> None:
        """After ``loss.backward()``: clip, update, advance a per-batch schedule."""
        if self.protocol.clip > 0:
            nn.utils.clip_grad_norm_(self.parameters, self.protocol.clip)
        self.optimizer.step()
        if self.per_batch is not None:
            self.per_batch.step()

    def end_epoch(self, val_loss: float) -> None:
        if self.per_epoch is not None:
            self.per_epoch.step(val_loss)
