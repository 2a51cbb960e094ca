"""Reliability diagrams: each estimator's observed coverage of its central intervals against the
nominal coverage, one panel per estimator, a line per target; on the diagonal, a calibrated σ."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from walkbench.harness.metrics import COVERAGE_LEVELS, nominal
from walkbench.simulation.vocabulary import TARGETS

from . import fig_scales
from .aggregate import CellRow

#: Colours of the targets' lines (the same on every panel).
TARGET_COLOURS = dict(zip(TARGETS, ("tab:blue", "tab:orange")))


def curve(row: CellRow, target: str) -> tuple[np.ndarray, np.ndarray]:
    """(nominal, observed) coverage at every level the row's selected trial measured."""
    sigma = row.errors[target].sigma
    levels = [p for p in COVERAGE_LEVELS if f"coverage_{p}" in sigma]
    return np.array([nominal(p) for p in levels]), np.array([sigma[f"coverage_{p}"] for p in levels])


def reliability_figure(path: Path, panels: list[tuple[str, CellRow]], window: int) -> Path:
    """One panel per (label, row), in the order given (rank order), each with both targets' curves."""
    n = len(panels)
    cols = min(n, 4)
    nrows = int(np.ceil(n / cols))
    fig = Figure(figsize=(2.9 * cols, 2.8 * nrows + 0.6))
    axes = fig.subplots(nrows, cols, squeeze=False, sharex=True, sharey=True)
    for k, (ax, (label, row)) in enumerate(zip(axes.ravel(), panels)):
        ax.plot([0, 1], [0, 1], color="grey", lw=0.8, ls="--")
        for target in TARGETS:
            if target in row.errors and row.errors[target].sigma:
                x, y = curve(row, target)
                ax.plot(x, y, "o-", ms=3, lw=1.2, color=TARGET_COLOURS[target], label=target)
        ax.set_title(label, fontsize=9)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_aspect("equal")
        if k % cols == 0:
            ax.set_ylabel("observed coverage")
        if k >= n - cols:  # the lowest panel of its column: its ticks are shown, whichever row it is on
            ax.set_xlabel("nominal coverage")
            ax.tick_params(labelbottom=True)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.suptitle(
        f"Reliability of the predictive σ at window {window}: share of test truths inside μ ± zσ (dashed: calibrated)",
        fontsize=10,
    )
    return fig_scales.save(fig, path)
