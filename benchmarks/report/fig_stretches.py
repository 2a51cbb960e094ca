"""The distribution of σ over contiguous stretches of the joined test walks (the thesis's test
condition), one panel per target, the thesis's σ and ours over the evenly spaced windows marked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from walkbench.simulation.vocabulary import QUANTITIES

from . import fig_scales

BINS = 40


def stretch_figure(
    path: Path, series: dict[str, np.ndarray], thesis: dict[str, float], ours: dict[str, float], length: int
) -> Path:
    """One histogram a target of ``series`` (target -> stretch σ), with vertical lines at ``thesis``'s
    and ``ours`` (target -> σ)."""
    fig = Figure(figsize=(4.2 * len(series), 3.2))
    for k, (target, sigmas) in enumerate(series.items()):
        ax = fig.add_subplot(1, len(series), k + 1)
        ax.hist(sigmas, bins=BINS, color="tab:blue", alpha=0.85)
        if target in thesis:
            ax.axvline(thesis[target], color="tab:red", ls="--", lw=1.2, label=f"thesis {thesis[target]:.3f}")
        if target in ours:
            ax.axvline(ours[target], color="black", lw=1.0, label=f"ours, all windows {ours[target]:.3f}")
        ax.set_xlabel(f"{QUANTITIES[target]}: σ of a {length}-sample stretch (normalised)", fontsize=8)
        ax.set_ylabel("stretches")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig_scales.save(fig, path)
