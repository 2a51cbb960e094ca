"""Figures. Plotting never computes: every number drawn comes from a metrics document or a frame.

Figures are drawn on ``matplotlib.figure.Figure`` objects and written with ``Figure.savefig``: no
pyplot, so no global backend is chosen and no figure is left registered in the process. One idea a
figure, each in its own module: ``fig_bars`` (σ per entry), ``fig_histograms`` (test errors),
``fig_reliability`` (how well each predictive σ covers),
``fig_sweep`` (σ against window), ``fig_boundary`` (where the error lives), ``fig_validation``
(validation loss per epoch); the words on them come from ``fig_labels``, the shared ranges and ticks
from ``fig_scales``. This module draws a run's three figures and chooses a suite's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from walkbench.harness import metrics
from walkbench.simulation.vocabulary import FEATURE_GROUPS, TARGETS, physical_axis

from . import (
    calibration,
    fig_bars,
    fig_boundary,
    fig_histograms,
    fig_labels,
    fig_reliability,
    fig_robustness,
    fig_scales,
    fig_stretches,
    fig_sweep,
    fig_validation,
    robustness,
    thesis,
    thesis_gap,
)
from .aggregate import BoundarySeries, CellDocument, CellRow


def run_figures(
    folder: Path, document: dict[str, Any], frame: pd.DataFrame, targets: list[str], stretch: int = 150
) -> list[Path]:
    """The three figures of a run (Fig. 5.3 a-c): validation loss, a stretch of predictions, histograms."""
    name = fig_labels.estimator_name(document["spec"]["estimator"])
    window = document["spec"].get("window")
    run_title = f"{name}, window {window}" if window else name
    paths = []

    fig = Figure(figsize=(6, 4))
    fig_validation.validation_curves(fig.subplots(), document, f"{run_title}: validation loss per epoch")
    paths.append(fig_scales.save(fig, folder / "validation_loss.png", dpi=90))

    # One walk's windows against the time they end at, so the x axis is the walk's own seconds.
    walk = frame["episode"].iloc[0] if "episode" in frame and len(frame) else None
    part = (frame if walk is None else frame[frame["episode"] == walk]).iloc[:stretch]
    timed = walk is not None and "t" in part
    fig = Figure(figsize=(9.5, 2.8 * len(targets)))
    axes = fig.subplots(len(targets), 1, squeeze=False)
    for ax, target in zip(axes[:, 0], targets):
        x = part["t"].to_numpy() if timed else np.arange(len(part))
        truth, prediction = part[f"{target}_true"].to_numpy(), part[f"{target}_pred"].to_numpy()
        ax.vlines(x, truth, prediction, color="black", lw=0.6)
        ax.plot(x, truth, "o", color="tab:red", ms=3, label="actual")
        ax.plot(x, prediction, "o", color="tab:blue", ms=3, label="estimate")
        ax.set_ylabel(f"{target} (normalised)")
        _physical_axis(ax, document, target)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.09, 1.0))  # beside the data, not on it
    if timed:
        axes[-1, 0].set_xlabel(
            "t (s) in the walk: where each test window ends (windows evenly spaced over the test walks)"
        )
        fig.suptitle(f"{run_title}: the {len(part)} test windows of test walk {walk}", fontsize=10)
    else:
        axes[-1, 0].set_xlabel("test window (evenly spaced over the test walks; the first of them)")
        fig.suptitle(f"{run_title}: the first {len(part)} test windows", fontsize=10)
    paths.append(fig_scales.save(fig, folder / "test_predictions.png", dpi=90))

    errors = [fig_histograms.window_errors(frame, target) for target in targets]
    fig = Figure(figsize=(5 * len(targets), 3.6))
    axes = fig.subplots(1, len(targets), squeeze=False)
    for ax, target, error in zip(axes[0], targets, errors):
        limits = fig_scales.central_range([error])  # one panel per target: its own range
        stats = document["test"][target]
        text = fig_histograms.stats_text(target, stats["mean"], stats["std"], stats.get("std_phys", float("nan")))
        fig_histograms.draw_histogram(ax, error, limits, f"{run_title}, {target}\n{text}")
        ax.set_xlabel(fig_histograms.ERROR_AXIS)
        ax.set_ylabel("test windows")
    share = f"{100 * fig_scales.CENTRAL_SHARE:.0f} %"
    # On one panel's width the title takes two lines, so that neither end is cut off.
    joint = "\n" if len(targets) == 1 else "; "
    fig.suptitle(f"Test error histograms{joint}x range: the central {share} of each target's errors", fontsize=10)
    paths.append(fig_scales.save(fig, folder / "error_histograms.png", dpi=90))
    return paths


def _physical_axis(ax, document: dict[str, Any], target: str) -> None:
    """A right-hand axis in the target's unit (deg; N/m for the stiffness kp), from the run's scaling."""
    scaling = document.get("scaling") or {}
    names = list(scaling.get("targets", []))
    if target not in names or target not in TARGETS:
        return
    k = names.index(target)
    scale, offset = float(scaling["target_std"][k]), float(scaling["target_mean"][k])
    axis = ax.secondary_yaxis("right", functions=(lambda v: v * scale + offset, lambda v: (v - offset) / scale))
    axis.set_ylabel(physical_axis(target), fontsize=8)


def suite_figures(
    folder: Path,
    rows: list[CellRow],
    docs: dict[str, CellDocument],
    boundary: BoundarySeries,
    since: BoundarySeries | None = None,
    with_thesis: bool = False,
) -> list[tuple[Path, str]]:
    """Every figure of a suite report, with its caption, headline first: σ per estimator, the error
    histograms, σ against window, the feature ablation, where the error lives, then the validation
    curves. ``boundary`` maps target -> {line label: (bin centres, sigma)} over the distance to a
    boundary, ``since`` the same over the time since the last boundary (the online metrics; no figure
    without a line). With a ranking the figures show its entries at the ranking window, best first;
    without one, every finished cell. ``with_thesis`` draws the thesis's published σ beside the cells
    named as its experiments (not for a smoke test)."""
    ok = [r for r in rows if r.ok]
    if not ok:
        return []
    window, entries = fig_labels.ranked_entries(ok)
    if window is not None:
        panels = [(fig_labels.entry_label(r), r) for r in entries]
        which = f"window {window}, one panel per estimator, best first"
    else:
        panels = [(fig_labels.cell_title(r.cell, r), r) for r in ok]
        which = "one panel per cell"
    colours = fig_labels.entry_colours([label for label, _ in panels])
    out: list[tuple[Path, str]] = []
    if window is not None:
        out.append(_bars(folder, panels, entries, window))
    out += _histograms(folder, panels, docs, which)
    if window is not None:
        out += _reliability(folder, panels, window)
    out += _sweep(folder, ok, colours, with_thesis, ranked=window is not None)
    out += _ablation(folder, ok)
    out += _boundaries(folder, boundary, since, colours)
    out += _validation(folder, panels, docs, which)
    return out


def _bars(folder: Path, panels: list[tuple[str, CellRow]], entries: list[CellRow], window: int) -> tuple[Path, str]:
    """The headline: test σ per target per ranked estimator."""
    title = f"Test σ per target per estimator, best first (window {window})"
    return (
        fig_bars.bars_figure(folder / "sigma_per_estimator.png", [t for t, _ in panels], entries, title),
        f"Test σ (normalised) per target per estimator at window {window}, best first; bars: 95 % "
        "interval over trials.",
    )


def _ablation(folder: Path, ok: list[CellRow]) -> list[tuple[Path, str]]:
    """The thesis network's σ per feature group, where the suite ran more than one group."""
    ablation = {r.features: r for r in thesis.ablation(ok, "features")}
    if len(ablation) <= 1:
        return []
    groups = [g for g in FEATURE_GROUPS if g in ablation]
    network = fig_labels.estimator_name(thesis.NETWORK)
    path = fig_bars.bars_figure(
        folder / "feature_ablation.png",
        [f"{g} features" for g in groups],
        [ablation[g] for g in groups],
        f"Feature ablation ({network}, window {thesis.SPEC.window})",
    )
    return [
        (
            path,
            "Which sensors carry which target: test σ (normalised) per feature group; bars: 95 % interval over trials.",
        )
    ]


def _boundaries(
    folder: Path, boundary: BoundarySeries, since: BoundarySeries | None, colours: dict
) -> list[tuple[Path, str]]:
    """Where the error lives: σ against the distance to a boundary, and (online) the time since one."""
    out = [
        (
            fig_boundary.boundary_figure(folder / "error_vs_boundary.png", boundary, colours),
            "Test error σ against the hip's signed distance to the nearest segment boundary (0.25 m bins).",
        )
    ]
    if since and any(since.values()):
        out.append(
            (
                fig_boundary.since_boundary_figure(folder / "sigma_vs_time_since_boundary.png", since, colours),
                "Online error σ against the time since the hip crossed the last segment boundary (0.1 s bins; "
                f"every sample of the test walks, in each estimator's first online mode; window {thesis.SPEC.window}).",
            )
        )
    return out


def _histograms(
    folder: Path, panels: list[tuple[str, CellRow]], docs: dict[str, CellDocument], which: str
) -> list[tuple[Path, str]]:
    """One histogram figure per target, a panel per (title, row) that estimates it."""
    out = []
    share = f"{100 * fig_scales.CENTRAL_SHARE:.0f} %"
    for target in TARGETS:
        estimating = [(title, r) for title, r in panels if target in r.errors]
        if estimating:
            path = fig_histograms.histogram_figure(folder / f"histograms_{target}.png", target, estimating, docs, which)
            out.append(
                (
                    path,
                    f"Test error histograms for {target} ({which}; errors normalised by the training labels' σ, "
                    f"μ and σ the selected trial's). The x range is the same on every panel and holds the central "
                    f"{share} of the errors pooled over the panels, leaving out any panel whose σ is over "
                    f"{fig_scales.FAR_ABOVE:g} times the best panel's (it would squash the rest); each panel "
                    "says how many fall outside.",
                )
            )
    return out


def closed_loop_figures(folder: Path, loop, ranked) -> list[tuple[Path, str]]:
    """The closed loop's fall-rate and speed figures, with their captions."""
    from . import fig_closed_loop

    return [
        (
            fig_closed_loop.falls_figure(folder / "closed_loop_falls.png", loop, ranked),
            "The share of walks that fell on each ground, blind, with the oracle's belief and with the belief of "
            "each training's best estimator (fewest falls over every ground); error bars: the 95 % Wilson interval.",
        ),
        (
            fig_closed_loop.speed_figure(folder / "closed_loop_speed.png", loop, ranked),
            "The mean forward speed on each ground of the same walkers (a walk that fell counts up to its fall).",
        ),
    ]


def stretch_figure(folder: Path, rows: list[CellRow], conditions: thesis_gap.Conditions) -> list[tuple[Path, str]]:
    """The σ of the thesis's network over contiguous stretches, with its caption (none without stretches)."""
    series = thesis_gap.stretch_series(conditions)
    row = thesis_gap.finished(rows).get(thesis.GAP_CELL)
    if not series or row is None or conditions.stretches is None:
        return []
    length, stride = thesis_gap.stretch_plan(conditions)
    ours = {t: e.std for t, e in row.errors.items()}
    path = fig_stretches.stretch_figure(
        folder / "sigma_over_stretches.png", series, thesis.PUBLISHED[thesis.GAP_CELL].sigma, ours, length
    )
    return [
        (
            path,
            f"σ of the thesis's network ({thesis.GAP_CELL}) over every contiguous stretch of {length} estimates of "
            f"the joined test walks, one starting every {stride}; dashed: the thesis's σ (Fig. 5.3, one such stretch); "
            "solid: ours over the 2,000 evenly spaced test windows.",
        )
    ]


def robustness_figures(folder: Path, m: robustness.Matrix) -> list[tuple[Path, str]]:
    """The robustness heat map and, where an entry has a predictive σ, its coverage map, with captions."""
    drawn = [
        (
            fig_robustness.heatmap_figure(folder / "robustness.png", m),
            "Each estimator's test σ under each shift over its own in-distribution σ (the selected trial's model, "
            "on the test windows of the shifted walks or sensors); rows best first in distribution. Red: worse "
            "under the shift; blue: better (a terrain shift's walks have other labels, so σ can fall).",
        )
    ]
    coverage = fig_robustness.coverage_figure(folder / "robustness_coverage.png", m)
    if coverage is not None:
        drawn.append(
            (
                coverage,
                "The share of each estimator's test windows whose truth lies in its predictive 95 % interval "
                "(μ ± 1.96σ, σ calibrated on in-distribution validation walks), in distribution and under each "
                "shift. White: the promised 0.95; red: below it, the σ too narrow for the errors the shift "
                "causes, so a user trusting it is misled.",
            )
        )
    return drawn


def _reliability(folder: Path, panels: list[tuple[str, CellRow]], window: int) -> list[tuple[Path, str]]:
    """The reliability diagrams of the ranked entries that have a predictive σ (none: no figure)."""
    with_sigma = [(label, r) for label, r in panels if calibration.has_sigma(r) and r.errors]
    if not with_sigma:
        return []
    path = fig_reliability.reliability_figure(folder / "reliability.png", with_sigma, window)
    levels = ", ".join(f"{p}" for p in metrics.COVERAGE_LEVELS)
    return [
        (
            path,
            f"Reliability of each estimator's predictive σ at window {window}, best first: the share of the test "
            f"windows whose truth lies in the central interval μ ± zσ of nominal coverage {levels} % (the 68 % "
            "point is μ ± σ). On the dashed diagonal the σ is calibrated; above it, too wide; below, too narrow.",
        )
    ]


def _sweep(
    folder: Path, ok: list[CellRow], colours: dict[str, str], with_thesis: bool, ranked: bool
) -> list[tuple[Path, str]]:
    """σ against window, for the estimators run at two windows or more (none: no figure)."""
    lines = fig_labels.sweep_lines(ok)
    if not lines:
        return []
    published = _published_sweep(ok) if with_thesis else {}
    label = f"thesis's {fig_labels.estimator_name(thesis.NETWORK)} (published)"
    drawn = fig_sweep.sweep_figure(folder / "sigma_vs_window.png", lines, colours, published, label)
    order = ", best first at the ranking window" if ranked else ""
    beside = f" Dashed: the thesis's own σ at the windows of its experiments (Figs. {_figures_of(ok)})."
    caption = (
        f"Test σ (normalised) against window per estimator{order}. An entry whose largest σ is over "
        f"{fig_scales.FAR_ABOVE:g} times the best entry's is drawn above a break, on a coarser scale."
        + (beside if published else "")
    )
    return [(drawn, caption)]


def _published_sweep(ok: list[CellRow]) -> fig_sweep.Reference:
    """The thesis's published σ (target -> window -> σ) at the windows of the thesis network's cells named
    as its experiments; a target with fewer than two windows is left out (no line to draw)."""
    out: fig_sweep.Reference = {t: {} for t in TARGETS}
    for row in thesis.ablation(ok, "window"):
        published = thesis.PUBLISHED.get(row.cell)
        if published is not None and row.window is not None:
            for target, sigma in published.sigma.items():
                out[target][int(row.window)] = sigma
    return {t: by_window for t, by_window in out.items() if len(by_window) >= 2}


def _figures_of(ok: list[CellRow]) -> str:
    """The thesis's figure numbers of the window experiments present, by window: ``"5.9, 5.8, 5.7, 5.3"``."""
    rows = sorted((r for r in thesis.ablation(ok, "window") if r.cell in thesis.PUBLISHED), key=lambda r: r.window or 0)
    return ", ".join(thesis.PUBLISHED[r.cell].figure for r in rows)


def _validation(
    folder: Path, panels: list[tuple[str, CellRow]], docs: dict[str, CellDocument], which: str
) -> list[tuple[Path, str]]:
    """The validation-curve figure, for the panels that train in epochs (none: no figure)."""
    curves = [(title, docs[r.cell].metrics) for title, r in panels]
    trained = [(title, doc) for title, doc in curves if fig_validation.trains_in_epochs(doc)]
    if not trained:
        return []
    closed = [title for title, doc in curves if not fig_validation.trains_in_epochs(doc)]
    without = f" Fitted without epochs, so not drawn: {', '.join(closed)}." if closed else ""
    path = fig_validation.validation_figure(folder / "validation_curves.png", trained, which)
    return [(path, f"Validation loss per epoch per trial ({which}); dots mark each trial's minimum.{without}")]
