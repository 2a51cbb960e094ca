"""σ against window, one line per entry (the thesis's Figs. 5.7-5.9 as one figure). Entries far above the
rest (the mean label, a filter that needs long windows) are drawn on an upper band of the same axis with
a coarser scale, so they keep their values without squashing the range where the others differ."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import NullLocator

from walkbench.simulation.vocabulary import TARGETS

from . import fig_scales
from .aggregate import CellRow

#: The lower band's height against the upper band's, when a panel has one.
LOWER_BAND = 2.6

SIGMA_AXIS = "test σ (normalised)"


def interval(row: CellRow, target: str) -> tuple[float, float, float]:
    """The selected trial's σ and its distances down and up to the trials' 95 % interval (zero when the
    interval is one trial's, or does not hold the selected value)."""
    errors = row.errors[target]
    lo, hi = errors.std_ci
    down = errors.std - min(lo, errors.std) if lo == lo else 0.0
    up = max(hi, errors.std) - errors.std if hi == hi else 0.0
    return errors.std, down, up


def _break_marks(upper: Axes, lower: Axes) -> None:
    """The two short diagonals on each side where the axis changes scale."""
    diagonal = [(-1.0, -0.5), (1.0, 0.5)]
    for ax, y in ((upper, 0), (lower, 1)):
        ax.plot([0, 1], [y, y], marker=diagonal, ms=8, ls="none", color="k", transform=ax.transAxes, clip_on=False)
    upper.spines["bottom"].set_visible(False)
    lower.spines["top"].set_visible(False)
    upper.tick_params(bottom=False, labelbottom=False)


#: target -> window -> σ: a published line drawn beside ours (the thesis's own figures).
Reference = dict[str, dict[int, float]]


def sweep_figure(
    path: Path,
    lines: list[tuple[str, dict[int, CellRow]]],
    colours: dict[str, str],
    reference: Reference | None = None,
    reference_label: str = "",
) -> Path:
    """``sweep_panels`` written to ``path``."""
    return fig_scales.save(sweep_panels(lines, colours, reference, reference_label), path)


def _panel(fig: Figure, cell: Any, top: float, highest: float) -> tuple[Any, Any]:
    """A target's axes in the grid ``cell``: one, or (when a line rises above ``top``) an upper band
    on a coarser scale over a lower one, with break marks; returns (upper, lower), the same axes for one."""
    if highest <= top:
        lower = fig.add_subplot(cell)
    else:
        bands = cell.subgridspec(2, 1, height_ratios=[1, LOWER_BAND], hspace=0.06)
        lower = fig.add_subplot(bands[1])
        upper = fig.add_subplot(bands[0], sharex=lower)
        upper.set_ylim(top, highest * 1.08)
        _break_marks(upper, lower)
    lower.set_ylim(0.0, top)
    return (upper if highest > top else lower), lower


def _line(axes: list[Any], by_window: dict[int, CellRow], target: str, colour: str | None, label: str) -> Any:
    """One entry's σ against window on each of ``axes``, with its 95 % interval; returns the legend handle."""
    steps = sorted(by_window)
    values = [interval(by_window[w], target) for w in steps]
    for ax in axes:
        drawn = ax.errorbar(
            steps,
            [v[0] for v in values],
            yerr=[[v[1] for v in values], [v[2] for v in values]],
            marker="o",
            ms=4,
            capsize=3,
            color=colour,
            label=label,
        )
    return drawn


def sweep_panels(
    lines: list[tuple[str, dict[int, CellRow]]],
    colours: dict[str, str],
    reference: Reference | None = None,
    reference_label: str = "",
) -> Figure:
    """One panel per target: each (label, window -> row) line's σ against window, in the order given
    (the legend's), coloured by ``colours`` (label -> colour); ``reference`` (target -> window -> σ),
    when given, dashed in grey as ``reference_label``."""
    windows = sorted({w for _, by_window in lines for w in by_window})
    fig = Figure(figsize=(10.5, 4.0), layout="constrained")
    grid = fig.add_gridspec(1, len(TARGETS))
    handles: dict[str, Any] = {}
    banded = False
    for column, target in enumerate(TARGETS):
        published = (reference or {}).get(target, {})
        maxima = [max(row.errors[target].std for row in by_window.values()) for _, by_window in lines]
        top = fig_scales.limited_top(maxima + ([max(published.values())] if published else []))
        highest = max(maxima + list(published.values()))
        upper, lower = _panel(fig, grid[0, column], top, highest)
        banded |= upper is not lower
        axes = [upper, lower] if upper is not lower else [lower]
        for (label, by_window), highest_here in zip(lines, maxima):
            # The upper band holds only the lines that reach it: a marker just below its edge would show.
            handles.setdefault(
                label, _line(axes if highest_here > top else [lower], by_window, target, colours.get(label), label)
            )
        if published:
            steps = sorted(published)
            for ax in axes if max(published.values()) > top else [lower]:
                (dashed,) = ax.plot(
                    steps, [published[w] for w in steps], "s--", color="0.45", ms=4, label=reference_label
                )
            handles.setdefault(reference_label, dashed)
        lower.set_xscale("log")
        lower.xaxis.set_minor_locator(NullLocator())
        lower.set_xticks(windows, [str(w) for w in windows])
        lower.set_xlabel("window (samples, log scale)")
        lower.set_ylabel(SIGMA_AXIS)
        upper.set_title(target, fontsize=10)
    title = "best first" if len(lines) > 1 else None
    fig.legend(list(handles.values()), list(handles), loc="outside right center", fontsize=8, title=title)
    above = "; above a break, a coarser scale" if banded else ""
    fig.suptitle(f"Test σ against window (the selected trial; bars: 95 % interval over trials{above})", fontsize=10)
    return fig
