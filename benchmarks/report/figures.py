"""Figures. Plotting never computes: every number drawn comes from a metrics document or a frame.

Figures are drawn on ``matplotlib.figure.Figure`` objects and written with ``Figure.savefig``: no
pyplot, so no global backend is chosen and no figure is left registered in the process.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from simulation.vocabulary import FEATURE_GROUPS, TARGETS

from . import ranking, thesis
from .aggregate import BoundarySeries, CellDocument, CellRow


def validation_curves(ax: Axes, trials: list[dict[str, Any]], title: str = "") -> None:
    """Validation loss per epoch per trial, each minimum marked (Fig. 5.3a)."""
    for k, trial in enumerate(trials):
        losses = trial.get("history", {}).get("val_loss") or []
        if not losses:
            ax.axhline(trial["best_val_loss"], color=f"C{k}", ls="--", label=f"trial {k + 1} (no epochs)")
            continue
        epochs = np.arange(1, len(losses) + 1)
        ax.plot(epochs, losses, color=f"C{k}", label=f"trial {k + 1}")
        best = int(np.argmin(losses))
        ax.annotate(
            f"{losses[best]:.4f}",
            (epochs[best], losses[best]),
            xytext=(0, 18),
            textcoords="offset points",
            ha="center",
            fontsize=7,
            arrowprops={"arrowstyle": "->", "color": f"C{k}"},
        )
    ax.set_xlabel("epoch")
    ax.set_ylabel("validation loss")
    ax.set_title(title or "validation loss per trial", fontsize=9)
    ax.legend(fontsize=7)


def run_figures(
    folder: Path, document: dict[str, Any], frame: pd.DataFrame, targets: list[str], stretch: int = 150
) -> list[Path]:
    """The three figures of a run (Fig. 5.3 a-c): validation loss, a stretch of predictions, histograms."""
    name = document["spec"]["estimator"]
    paths = []

    fig = Figure(figsize=(6, 4))
    validation_curves(fig.subplots(), document["trials"], f"{name}: validation loss per trial")
    fig.tight_layout()
    paths.append(folder / "validation_loss.png")
    fig.savefig(paths[-1], dpi=90)

    part = frame.iloc[:stretch]
    fig = Figure(figsize=(9, 2.8 * len(targets)))
    axes = fig.subplots(len(targets), 1, squeeze=False)
    for ax, target in zip(axes[:, 0], targets):
        x = np.arange(len(part))
        truth, prediction = part[f"{target}_true"].to_numpy(), part[f"{target}_pred"].to_numpy()
        ax.vlines(x, truth, prediction, color="black", lw=0.6)
        ax.plot(x, truth, "o", color="tab:red", ms=3, label="actual")
        ax.plot(x, prediction, "o", color="tab:blue", ms=3, label="estimate")
        ax.set_ylabel(f"{target} (normalised)")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("test window")
    fig.suptitle(f"{name}: test predictions", fontsize=10)
    fig.tight_layout()
    paths.append(folder / "test_predictions.png")
    fig.savefig(paths[-1], dpi=90)

    fig = Figure(figsize=(5 * len(targets), 3.6))
    axes = fig.subplots(1, len(targets), squeeze=False)
    for ax, target in zip(axes[0], targets):
        error = frame[f"{target}_pred"].to_numpy() - frame[f"{target}_true"].to_numpy()
        stats = document["test"][target]
        ax.hist(error, bins=80, color="tab:blue", alpha=0.8)
        ax.set_title(f"{target}: mu = {stats['mean']:.3f}, sigma = {stats['std']:.3f}", fontsize=9)
        ax.set_xlabel("error (normalised)")
    fig.tight_layout()
    paths.append(folder / "error_histograms.png")
    fig.savefig(paths[-1], dpi=90)
    return paths


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    return path


def _paired_bars(ax, x: np.ndarray, rows: list[CellRow]) -> None:
    """One bar per target at each x, side by side: a row's σ with its interval as error bars."""
    for k, target in enumerate(TARGETS):
        values = [_interval(row, target) for row in rows]
        ax.bar(
            x + (k - 0.5) * 0.38,
            [v[0] for v in values],
            width=0.38,
            label=target,
            yerr=[[v[1] for v in values], [v[2] for v in values]],
            capsize=3,
        )


def _interval(row: CellRow, target: str) -> tuple[float, float, float]:
    t = row.errors[target]
    lo, hi = t.std_ci
    return t.std, t.std - min(lo, t.std), max(hi, t.std) - t.std


def suite_figures(
    folder: Path,
    rows: list[CellRow],
    docs: dict[str, CellDocument],
    boundary: BoundarySeries,
    since: BoundarySeries | None = None,
) -> list[tuple[Path, str]]:
    """Every figure of a suite report, with its caption; ``boundary`` maps target -> {line label:
    (bin centres, sigma)} over the distance to a boundary, ``since`` the same over the time since
    the last boundary (the online metrics; no figure without a line)."""
    ok = [r for r in rows if r.ok]
    out: list[tuple[Path, str]] = []
    if not ok:
        return out
    n = len(ok)
    cols = min(3, n)
    nrows = int(np.ceil(n / cols))
    fig = Figure(figsize=(4.2 * cols, 3.0 * nrows))
    axes = fig.subplots(nrows, cols, squeeze=False)
    for ax, row in zip(axes.ravel(), ok):
        validation_curves(ax, docs[row.cell].metrics["trials"], row.cell)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    out.append(
        (
            _save(fig, folder / "validation_curves.png"),
            "Validation loss per epoch per cell; arrows mark each trial's minimum.",
        )
    )

    for target in TARGETS:
        cells = [r for r in ok if target in r.errors]  # the cells that estimate this target
        if not cells:
            continue
        cols = min(3, len(cells))
        nrows = int(np.ceil(len(cells) / cols))
        fig = Figure(figsize=(4.2 * cols, 2.8 * nrows))
        axes = fig.subplots(nrows, cols, squeeze=False)
        for ax, row in zip(axes.ravel(), cells):
            frame = docs[row.cell].predictions
            error = frame[f"{target}_pred"].to_numpy() - frame[f"{target}_true"].to_numpy()
            ax.hist(error, bins=60, color="tab:blue", alpha=0.8)
            errors = row.errors[target]
            ax.set_title(f"{row.cell}: μ {errors.mean:.3f}, σ {errors.std:.3f}", fontsize=8)
        for ax in axes.ravel()[len(cells) :]:
            ax.axis("off")
        out.append(
            (_save(fig, folder / f"histograms_{target}.png"), f"Test error histograms for {target} (normalised).")
        )

    fig = Figure(figsize=(11, 3.8))
    for ax, target in zip(fig.subplots(1, len(TARGETS), squeeze=False)[0], TARGETS):
        for k, (cell, (centres, sigma)) in enumerate(boundary.get(target, {}).items()):
            ax.plot(centres, sigma, marker="o", ms=3, color=f"C{k % 10}", label=cell)
        ax.axvline(0, color="gray", lw=0.8)
        ax.set_xlabel("hip distance to the nearest segment boundary (m; negative before it)")
        ax.set_ylabel(f"{target} error σ (normalised)")
        ax.set_title(f"Where the {target} error lives", fontsize=9)
        ax.legend(fontsize=6)
    out.append(
        (
            _save(fig, folder / "error_vs_boundary.png"),
            "Test error σ against the hip's signed distance to the nearest segment boundary (0.25 m bins).",
        )
    )

    if since and any(since.values()):
        out.append(
            (
                _since_boundary_figure(folder / "sigma_vs_time_since_boundary.png", since),
                "Online error σ against the time since the hip crossed the last segment boundary (0.1 s bins; "
                f"every sample of the test walks, in each estimator's first online mode; window {thesis.SPEC.window}).",
            )
        )

    table = ranking.comparable(ok)
    _, multi = ranking.window_table(table)  # the estimators run at two windows or more
    if multi:
        fig = Figure(figsize=(11, 3.8))
        for ax, target in zip(fig.subplots(1, len(TARGETS), squeeze=False)[0], TARGETS):
            for k, (estimator, windows) in enumerate(sorted(multi.items())):
                cells = [windows[w] for w in sorted(windows)]
                values = [_interval(c, target) for c in cells]
                ax.errorbar(
                    sorted(windows),
                    [v[0] for v in values],
                    yerr=[[v[1] for v in values], [v[2] for v in values]],
                    marker="o",
                    capsize=3,
                    color=f"C{k}",
                    label=estimator,
                )
            ax.set_xlabel("window (samples)")
            ax.set_ylabel(f"{target} error σ")
            ax.set_title(f"{target}: σ against window (95 % interval over trials)", fontsize=9)
            ax.legend(fontsize=7)
        out.append((_save(fig, folder / "sigma_vs_window.png"), "Test error σ against window size per target."))

    ablation = {r.features: r for r in thesis.ablation(ok, "features")}
    if len(ablation) > 1:
        fig = Figure(figsize=(6, 3.8))
        ax = fig.subplots()
        groups = [g for g in FEATURE_GROUPS if g in ablation]
        x = np.arange(len(groups))
        _paired_bars(ax, x, [ablation[g] for g in groups])
        ax.set_xticks(x, [f"{g} features" for g in groups])
        ax.set_ylabel("test error σ (normalised)")
        ax.set_title(f"Feature ablation ({thesis.NETWORK.upper()}, window {thesis.SPEC.window})", fontsize=9)
        ax.legend(fontsize=7)
        out.append(
            (_save(fig, folder / "feature_ablation.png"), "Which sensors carry which target: σ per feature group.")
        )

    window = ranking.ranking_window(table)
    if window is not None:
        fig = Figure(figsize=(7, 3.8))
        ax = fig.subplots()
        order = ranking.ranked(table, window)
        names = [str(r.estimator) for r in order]
        x = np.arange(len(names))
        _paired_bars(ax, x, order)
        ax.set_xticks(x, names)
        ax.set_ylabel("test error σ (normalised)")
        ax.set_title(f"σ per target per estimator (window {window}; 95 % interval over trials)", fontsize=9)
        ax.legend(fontsize=7)
        out.append((_save(fig, folder / "sigma_per_estimator.png"), "Test error σ per target per estimator."))
    return out


def _since_boundary_figure(path: Path, since: BoundarySeries) -> Path:
    """One panel per target: each line's error sigma against the time since the last boundary."""
    fig = Figure(figsize=(11, 3.8))
    for ax, target in zip(fig.subplots(1, len(TARGETS), squeeze=False)[0], TARGETS):
        for k, (label, (centres, sigma)) in enumerate(since.get(target, {}).items()):
            ax.plot(centres, sigma, marker="o", ms=3, color=f"C{k % 10}", label=label)
        ax.set_xlabel("time since the hip crossed the last segment boundary (s)")
        ax.set_ylabel(f"{target} error σ (normalised)")
        ax.set_title(f"{target}: online error after a boundary", fontsize=9)
        ax.legend(fontsize=6)
    return _save(fig, path)
