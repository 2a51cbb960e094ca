"""The robustness heat maps: estimator x shift, one panel per target. The σ under the shift over the
in-distribution σ (white is no change, red worse, blue better, a log colour scale), and the share of
test windows whose truth lies in the predictive 95 % interval (white at the nominal 0.95, red below:
the σ too narrow for the errors the shift causes, blue above)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import ListedColormap, TwoSlopeNorm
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


#: The nominal coverage of the predictive interval, the coverage map's white.
NOMINAL = 0.95


def coverage_figure(path: Path, m: Matrix) -> Path | None:
    """The coverage of each entry's predictive 95 % interval, in distribution and under each shift, as
    two heat maps annotated with the share; None when no entry has a predictive σ."""
    entries = m.with_sigma()
    if not entries:
        return None
    columns = [("", "in distribution"), *((name, description) for name, description, _ in m.shifts)]
    n_rows, n_cols = len(entries), len(columns)
    fig = Figure(figsize=(2.0 + 1.05 * n_cols * 2, 1.6 + 0.42 * n_rows), layout="constrained")
    axes = fig.subplots(1, len(TARGETS), squeeze=False, sharey=True)[0]
    for ax, target in zip(axes, TARGETS):
        grid = np.array([[m.coverage(e, shift, target) for shift, _ in columns] for e in entries])
        image = ax.imshow(_colour_position(grid), cmap=_COVERAGE_MAP, vmin=0.0, vmax=1.0, aspect="auto")
        for i in range(n_rows):
            for j in range(n_cols):
                if np.isfinite(grid[i, j]):
                    colour = "white" if grid[i, j] < 0.5 else "black"
                    ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=7, color=colour)
        ax.set_xticks(range(n_cols), [d for _, d in columns], rotation=35, ha="right", fontsize=8)
        ax.set_yticks(range(n_rows), entries, fontsize=8)
        ax.set_title(f"{target}: coverage of the 95 % interval", fontsize=9)
    colourbar = fig.colorbar(image, ax=list(axes), shrink=0.8)
    ticks = np.array([0.0, 0.25, 0.5, 0.75, NOMINAL, 1.0])
    colourbar.set_ticks(list(_colour_position(ticks)), labels=[f"{t:g}" for t in ticks])
    colourbar.ax.tick_params(labelsize=8)
    colourbar.set_label("share of truths inside μ ± 1.96σ (0.95: as promised)", fontsize=8)
    fig.suptitle("Robustness: does each estimator's σ still cover its errors under each shift?", fontsize=10)
    return fig_scales.save(fig, path)


#: How far into the blues a coverage of 1 goes: an interval too wide is a lesser fault than one too
#: narrow, and the few shares between 0.95 and 1 must not outshout the reds.
OVER_NOMINAL = 0.2


#: Red-white-blue cut where a coverage of 1 lands, so that the colour bar shows only colours drawn.
_COVERAGE_MAP = ListedColormap(colormaps["RdBu"](np.linspace(0.0, 0.5 + OVER_NOMINAL, 256)))


def _colour_position(coverage: np.ndarray) -> np.ndarray:
    """A coverage's place on the coverage map, 0 to 1: RdBu's deep red to white for 0 to the nominal
    0.95, then white to RdBu's light blue at ``0.5 + OVER_NOMINAL`` for 0.95 to 1."""
    coverage = np.asarray(coverage, dtype=np.float64)
    below = 0.5 * coverage / NOMINAL
    above = 0.5 + OVER_NOMINAL * (coverage - NOMINAL) / (1.0 - NOMINAL)
    return np.where(coverage <= NOMINAL, below, above) / (0.5 + OVER_NOMINAL)


def _value(m: Matrix, entry: str, shift: str, target: str) -> float:
    r = m.ratios.get((entry, shift, target))
    return r.ratio if r is not None else float("nan")
