"""The robustness heat map: estimator x shift, the σ under the shift over the in-distribution σ,
one panel per target; white is no change, red worse, blue better (a log colour scale)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure

from walkbench.simulation.vocabulary import TARGETS

from . import fig_scales
from .robustness import Matrix


def heatmap_figure(path: Path, m: Matrix) -> Path:
    """The matrix ``m`` drawn as two heat maps side by side, every cell annotated with its ratio."""
    n_rows, n_cols = len(m.entries), len(m.shifts)
    fig = Figure(figsize=(2.0 + 1.05 * n_cols * 2, 1.6 + 0.42 * n_rows), layout="constrained")
    axes = fig.subplots(1, len(TARGETS), squeeze=False, sharey=True)[0]
    grids = {t: np.array([[_value(m, e, s, t) for s, _, _ in m.shifts] for e in m.entries]) for t in TARGETS}
    finite = np.concatenate([g[np.isfinite(g)] for g in grids.values()])
    top = max(1.0, float(np.abs(np.log2(finite)).max())) if finite.size else 1.0
    norm = TwoSlopeNorm(vmin=-top, vcenter=0.0, vmax=top)
    for ax, target in zip(axes, TARGETS):
        grid = grids[target]
        image = ax.imshow(np.log2(grid), cmap="RdBu_r", norm=norm, aspect="auto")
        for i in range(n_rows):
            for j in range(n_cols):
                if np.isfinite(grid[i, j]):
                    dark = abs(np.log2(grid[i, j])) > 0.6 * top  # white on the deepest reds and blues
                    colour = "white" if dark else "black"
                    ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=7, color=colour)
        ax.set_xticks(range(n_cols), [d for _, d, _ in m.shifts], rotation=35, ha="right", fontsize=8)
        ax.set_yticks(range(n_rows), m.entries, fontsize=8)
        ax.set_title(f"{target}: σ under the shift / σ in distribution", fontsize=9)
    colourbar = fig.colorbar(image, ax=list(axes), shrink=0.8)
    ticks = [k for k in range(-int(top), int(top) + 1)]
    colourbar.set_ticks(ticks, labels=[f"×{2.0**k:g}" for k in ticks], fontsize=8)
    colourbar.set_label("σ ratio (log scale; ×1: unchanged)", fontsize=8)
    fig.suptitle("Robustness: each estimator's test σ under each shift, relative to its own", fontsize=10)
    return fig_scales.save(fig, path)


def _value(m: Matrix, entry: str, shift: str, target: str) -> float:
    r = m.ratios.get((entry, shift, target))
    return r.ratio if r is not None else float("nan")
