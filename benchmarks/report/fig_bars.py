"""σ as paired bars, one pair (slope, compliance) per entry: the ranking at one window, and the thesis's
feature ablation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from walkbench.simulation.vocabulary import TARGETS

from . import fig_scales, fig_sweep
from .aggregate import CellRow


def paired_bars(ax: Axes, names: list[str], rows: list[CellRow]) -> None:
    """One bar per target at each name, side by side: a row's σ with its 95 % interval over trials."""
    x = np.arange(len(rows))
    for k, target in enumerate(TARGETS):
        values = [fig_sweep.interval(row, target) for row in rows]
        ax.bar(
            x + (k - 0.5) * 0.38,
            [v[0] for v in values],
            width=0.38,
            label=target,
            yerr=[[v[1] for v in values], [v[2] for v in values]],
            capsize=3,
        )
    ax.set_xticks(x, names, fontsize=9)
    ax.set_ylabel(fig_sweep.SIGMA_AXIS)
    ax.legend(fontsize=8)


def bars_figure(path: Path, names: list[str], rows: list[CellRow], title: str) -> Path:
    """``paired_bars`` of ``rows`` named ``names``, in the order given, titled."""
    fig = Figure(figsize=(max(6.0, 0.95 * len(rows) + 2), 3.8))
    ax = fig.subplots()
    paired_bars(ax, names, rows)
    ax.set_title(title, fontsize=10)
    return fig_scales.save(fig, path)
