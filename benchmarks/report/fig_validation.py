"""Validation loss per epoch (the thesis's Figs. 5.3a-5.11a): one line per trial, each trial's minimum
marked on its line and printed in the legend (labels at the minima would sit on top of each other).
Only runs that train in epochs have curves; a closed-form fit has one validation loss and no figure."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from . import fig_scales

#: Room above the highest curve for the legend, as a share of the curves' range.
LEGEND_ROOM = 0.45


def epoch_losses(trial: dict[str, Any]) -> list[float]:
    """A trial's validation loss after each epoch (empty for a fit without epochs)."""
    return list((trial.get("history") or {}).get("val_loss") or [])


def trains_in_epochs(document: dict[str, Any]) -> bool:
    """Whether a run's ``metrics.json`` has a validation curve: some trial recorded epochs."""
    return any(epoch_losses(t) for t in document.get("trials", []))


def minimum_label(k: int, losses: list[float], selected: bool) -> str:
    """A trial's legend entry: ``"trial 2: min 0.0730 at epoch 18 (selected)"``."""
    best = int(np.argmin(losses))
    return f"trial {k + 1}: min {losses[best]:.4f} at epoch {best + 1}" + (" (selected)" if selected else "")


def validation_curves(ax: Axes, document: dict[str, Any], title: str) -> None:
    """Each trial's validation loss against epoch, its minimum marked; whole-number epoch ticks. A run
    with no epochs says so in the panel, with its trials' validation losses."""
    trials = document.get("trials", [])
    selected = document.get("selected_trial")
    ax.set_title(title, fontsize=9)
    if not trains_in_epochs(document):
        values = ", ".join(f"{t['best_val_loss']:.4f}" for t in trials)
        ax.text(0.5, 0.5, f"fitted without epochs\nvalidation loss per trial: {values}", ha="center", va="center")
        ax.set_axis_off()
        return
    for k, trial in enumerate(trials):
        losses = epoch_losses(trial)
        if not losses:
            continue
        epochs = np.arange(1, len(losses) + 1)
        best = int(np.argmin(losses))
        ax.plot(epochs, losses, color=f"C{k}", lw=1.2, label=minimum_label(k, losses, k == selected))
        ax.plot(epochs[best], losses[best], "o", color=f"C{k}", ms=6, mec="black", mew=0.8)
    fig_scales.integer_ticks(ax)
    low, high = ax.get_ylim()
    ax.set_ylim(low, high + LEGEND_ROOM * (high - low))  # the legend sits above the curves, not on them
    ax.set_xlabel("epoch")
    ax.set_ylabel("validation MSE (normalised)")
    ax.legend(fontsize=8, loc="upper right")


def validation_figure(path: Path, panels: list[tuple[str, dict[str, Any]]], heading: str) -> Path:
    """One panel per (title, metrics document), in the order given; ``heading`` says what they are."""
    n = len(panels)
    cols = min(n, 3)  # three across stays within the report page's width at full size
    nrows = int(np.ceil(n / cols))
    fig = Figure(figsize=(3.9 * cols, 3.0 * nrows + 0.5))
    axes = fig.subplots(nrows, cols, squeeze=False)
    for ax, (title, document) in zip(axes.ravel(), panels):
        validation_curves(ax, document, title)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.suptitle(f"Validation loss per epoch, {heading}; dots: each trial's minimum", fontsize=10)
    return fig_scales.save(fig, path)
