"""Where the error lives: σ against the hip's distance to the nearest segment boundary (test windows), and
against the time since the hip crossed one (online, every sample). One line per entry, in the order given."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from walkbench.simulation.vocabulary import TARGETS

from . import fig_scales
from .aggregate import BoundarySeries


def line_colour(label: str, colours: dict[str, str], k: int) -> str:
    """A line's colour: its entry's (a label may add ``, mode`` to the entry's), else the k-th."""
    return colours.get(label) or colours.get(label.rsplit(", ", 1)[0]) or f"C{k % 10}"


def _legend_right(fig: Figure, axes: Any) -> None:
    """One legend for the panels, right of them: every line once, in the order first drawn."""
    entries: dict[str, Any] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    if entries:
        fig.legend(list(entries.values()), list(entries), loc="outside right center", fontsize=8)


def boundary_figure(path: Path, boundary: BoundarySeries, colours: dict[str, str]) -> Path:
    """One panel per target: each line's error σ against the distance to the nearest boundary."""
    fig = Figure(figsize=(11, 4.0), layout="constrained")
    axes = fig.subplots(1, len(TARGETS), squeeze=False)[0]
    for ax, target in zip(axes, TARGETS):
        for k, (label, (centres, sigma)) in enumerate(boundary.get(target, {}).items()):
            ax.plot(centres, sigma, marker="o", ms=3, color=line_colour(label, colours, k), label=label)
        ax.axvline(0, color="gray", lw=0.8)
        ax.set_xlabel("hip to the nearest segment boundary (m; < 0 before it)")
        ax.set_ylabel(f"{target} test σ (normalised)")
        ax.set_title(f"Where the {target} error lives", fontsize=10)
    _legend_right(fig, axes)
    return fig_scales.save(fig, path)


def since_boundary_figure(path: Path, since: BoundarySeries, colours: dict[str, str] | None = None) -> Path:
    """One panel per target: each line's error sigma against the time since the last boundary."""
    fig = Figure(figsize=(11, 3.8), layout="constrained")
    axes = fig.subplots(1, len(TARGETS), squeeze=False)[0]
    for ax, target in zip(axes, TARGETS):
        for k, (label, (centres, sigma)) in enumerate(since.get(target, {}).items()):
            ax.plot(centres, sigma, marker="o", ms=3, color=line_colour(label, colours or {}, k), label=label)
        ax.set_xlabel("time since the hip crossed a segment boundary (s)")
        ax.set_ylabel(f"{target} online σ (normalised)")
        ax.set_title(f"{target}: online error after a boundary", fontsize=10)
    _legend_right(fig, axes)
    return fig_scales.save(fig, path)
