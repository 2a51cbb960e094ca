"""Test error histograms (the thesis's Figs. 5.3c-5.11c): one panel per entry, the same bins and x range
on every panel of a figure, so the panels compare at a glance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from walkbench.simulation.vocabulary import TARGETS

from . import fig_scales
from .aggregate import CellDocument, CellRow
from .ranking import FINDING_DIGITS

#: A histogram's bins across its x range.
BINS = 60

#: The x axis of every error histogram.
ERROR_AXIS = "test error (estimate − truth), normalised σ units"


def window_errors(frame: pd.DataFrame, target: str) -> np.ndarray:
    """Estimate minus label on each test window, normalised: shape (n,)."""
    return frame[f"{target}_pred"].to_numpy(np.float64) - frame[f"{target}_true"].to_numpy(np.float64)


def stats_text(target: str, mean: float, std: float, std_phys: float = float("nan")) -> str:
    """``"μ -0.029, σ 0.171 (0.41 deg)"``: a test error's mean and σ (normalised), the σ also in the
    target's unit when the run recorded it."""
    text = f"μ {mean:+.3f}, σ {std:.3f}"
    if std_phys is not None and np.isfinite(std_phys):
        text += f" ({std_phys:.{FINDING_DIGITS.get(target, 2)}f} {TARGETS[target]})"
    return text


def draw_histogram(ax: Axes, errors: np.ndarray, limits: tuple[float, float], title: str) -> int:
    """One panel: the errors binned over ``limits``, zero marked; returns how many fall outside."""
    edges = np.linspace(limits[0], limits[1], BINS + 1).tolist()  # the same bins on every panel
    ax.hist(errors, bins=edges, color="tab:blue", alpha=0.85)
    ax.axvline(0.0, color="black", lw=0.7)
    ax.set_xlim(limits)
    ax.set_title(title, fontsize=9)
    outside = fig_scales.count_outside(errors, limits)
    if outside:
        ax.text(0.98, 0.95, f"{outside} outside", transform=ax.transAxes, ha="right", va="top", fontsize=8)
    return outside


def histogram_figure(
    path: Path, target: str, panels: list[tuple[str, CellRow]], docs: dict[str, CellDocument], heading: str
) -> Path:
    """``histogram_panels`` written to ``path``."""
    return fig_scales.save(histogram_panels(target, panels, docs, heading), path)


def histogram_panels(
    target: str, panels: list[tuple[str, CellRow]], docs: dict[str, CellDocument], heading: str
) -> Figure:
    """One panel per (title, row), in the order given: the row's test errors on ``target``. ``heading``
    says what the panels are ("window 30, one panel per estimator, best first")."""
    errors = [window_errors(docs[row.cell].predictions, target) for _, row in panels]
    # The range is fitted to the panels near the best: a baseline's spread would squash every other panel.
    near = fig_scales.near_the_best([row.errors[target].std for _, row in panels])
    limits = fig_scales.central_range([e for e, keep in zip(errors, near) if keep] or errors)
    left_out = [title for (title, _), keep in zip(panels, near) if not keep]
    n = len(panels)
    cols = min(3, n)
    nrows = int(np.ceil(n / cols))
    fig = Figure(figsize=(3.7 * cols, 2.5 * nrows + 0.6))
    axes = fig.subplots(nrows, cols, squeeze=False)
    outside = 0
    for k, (ax, (title, row), error) in enumerate(zip(axes.ravel(), panels, errors)):
        stats = row.errors[target]
        text = stats_text(target, stats.mean, stats.std, stats.std_phys)
        outside += draw_histogram(ax, error, limits, f"{title}\n{text}")
        if k % cols == 0:
            ax.set_ylabel("test windows")
        if k + cols >= n:  # no panel below this one: it carries the x axis's label
            ax.set_xlabel(ERROR_AXIS)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    total = sum(e.size for e in errors)
    pooled = "the errors pooled over the panels" + (f" but {', '.join(left_out)}" if left_out else "")
    fig.suptitle(
        f"{target.capitalize()} test error, {heading}\nx range: the central {100 * fig_scales.CENTRAL_SHARE:.0f} % "
        f"of {pooled}, the same on every panel ({outside} of {total} windows outside)",
        fontsize=10,
    )
    return fig
