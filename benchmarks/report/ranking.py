"""Estimators ranked against each other: which to trust, and with what window.

Pure functions over the report's cell rows (``aggregate.CellRow``) and the cells' test predictions;
``tables`` and ``report`` print what they return. Two estimators are compared on the *same* test windows, so the
interval of a difference comes from a paired bootstrap over those windows (the spread between
trials, 1-3 of them, is too thin to separate two estimators).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from walkbench.harness.spec import RunSpec
from walkbench.simulation.vocabulary import TARGETS

from .aggregate import CellRow

#: The spec's defaults: the features, targets and width the compared cells share.
DEFAULT = RunSpec(estimator="-")

#: estimator -> window -> row
Table = dict[str, dict[int, CellRow]]


def comparable(rows: list[CellRow]) -> Table:
    """entry -> window -> row, for the finished cells that differ only in estimator, window and the
    hyperparameters a cell sets (all features, both targets, the default width, the hip's labels, the
    suite's own dataset: a cell trained and tested on other walks is not compared with the rest). An
    entry is the estimator's name, or the cell's where it sets hyperparameters (``CellRow.entry``)."""
    out: Table = {}
    for row in rows:
        if (
            row.ok
            and row.estimator is not None
            and row.window is not None
            and row.features == DEFAULT.features
            and row.targets == DEFAULT.targets
            and row.width == DEFAULT.width
            and (row.label_source or DEFAULT.label_source) == DEFAULT.label_source
            and not row.dataset
            and all(row.errors.get(t) for t in TARGETS)
        ):
            out.setdefault(str(row.entry), {})[int(row.window)] = row
    return out


def ranking_window(table: Table) -> int | None:
    """The window most estimators share (the default window on a tie); None with fewer than two."""
    counts: dict[int, int] = {}
    for windows in table.values():
        for window in windows:
            counts[window] = counts.get(window, 0) + 1
    if not counts or max(counts.values()) < 2:
        return None
    return max(counts, key=lambda w: (counts[w], w == DEFAULT.window, w))


def score(row: CellRow) -> float:
    """What the ranking sorts by: the test error σ averaged over the targets (normalised units)."""
    return float(np.mean([row.errors[t].std for t in TARGETS]))


def ranked(table: Table, window: int) -> list[CellRow]:
    """The rows at ``window``, best (lowest mean σ) first."""
    return sorted((w[window] for w in table.values() if window in w), key=score)


def paired_sigma_difference(
    frame_a: pd.DataFrame,
    frame_b: pd.DataFrame,
    target: str,
    *,
    level: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> dict[str, Any]:
    """σ(error of a) − σ(error of b) on the test windows both were scored on (matched by walk
    and time), with a percentile bootstrap interval over those windows resampled jointly."""
    a = frame_a.set_index(["episode", "t"])
    b = frame_b.set_index(["episode", "t"])
    common = a.index.intersection(b.index)
    error_a = (a.loc[common, f"{target}_pred"] - a.loc[common, f"{target}_true"]).to_numpy(np.float64)
    error_b = (b.loc[common, f"{target}_pred"] - b.loc[common, f"{target}_true"]).to_numpy(np.float64)
    n = error_a.size
    if n < 2:
        return {"diff": float("nan"), "lo": float("nan"), "hi": float("nan"), "n": n}
    rng = np.random.default_rng(seed)
    diffs = np.empty(n_resamples)
    for k in range(n_resamples):
        index = rng.integers(0, n, size=n)
        diffs[k] = error_a[index].std() - error_b[index].std()
    alpha = (1.0 - level) / 2.0
    return {
        "diff": float(error_a.std() - error_b.std()),
        "lo": float(np.quantile(diffs, alpha)),
        "hi": float(np.quantile(diffs, 1.0 - alpha)),
        "n": n,
    }


def neighbour_differences(order: list[CellRow], predictions: dict[str, pd.DataFrame]) -> list[dict[str, Any]]:
    """Each estimator against the next in the ranking, per target: the paired σ difference."""
    out = []
    for first, second in zip(order, order[1:]):
        for target in TARGETS:
            d = paired_sigma_difference(predictions[first.cell], predictions[second.cell], target)
            out.append({"a": first.entry, "b": second.entry, "target": target, **d})
    return out


def variant_differences(order: list[CellRow], predictions: dict[str, pd.DataFrame]) -> list[dict[str, Any]]:
    """Each entry that is an estimator with hyperparameters of its own (``lstm_tuned``) against the
    same estimator's default entry (``lstm``), per target: the paired σ difference."""
    by_entry = {r.entry: r for r in order}
    out = []
    for row in order:
        base = by_entry.get(row.estimator)
        if row.entry == row.estimator or base is None:
            continue
        for target in TARGETS:
            d = paired_sigma_difference(predictions[row.cell], predictions[base.cell], target)
            out.append({"a": row.entry, "b": base.entry, "target": target, **d})
    return out


def _verdicts(differences: list[dict[str, Any]]) -> list[str]:
    """One sentence a paired difference: its interval and whether it separates the two."""
    out = []
    for d in differences:
        if not np.isfinite(d["diff"]):
            continue
        separated = d["hi"] < 0 or d["lo"] > 0
        verdict = (
            f"{d['a'] if d['diff'] < 0 else d['b']} is better" if separated else "not separable on these test windows"
        )
        out.append(
            f"{d['a']} vs {d['b']} on {d['target']}: σ difference {d['diff']:+.3f} "
            f"[{d['lo']:+.3f}, {d['hi']:+.3f}] over {d['n']} paired test windows: {verdict}."
        )
    return out


def _variant_findings(order: list[CellRow], predictions: dict[str, pd.DataFrame]) -> list[str]:
    """The variants' sentences, less any pair the ranking's neighbours already compare (a tuned entry
    ranked next to its own estimator would otherwise be said twice)."""
    adjacent = {frozenset((a.entry, b.entry)) for a, b in zip(order, order[1:])}
    return _verdicts(
        [d for d in variant_differences(order, predictions) if frozenset((d["a"], d["b"])) not in adjacent]
    )


def window_table(table: Table) -> tuple[list[int], Table]:
    """The windows any estimator was run at, and the estimators run at two or more of them."""
    windows = sorted({w for v in table.values() for w in v})
    return windows, {e: v for e, v in table.items() if len(v) >= 2}


#: Decimals of a physical σ in the findings' sentences, per target.
FINDING_DIGITS: dict[str, int] = dict(zip(TARGETS, (2, 0)))


def findings(table: Table, predictions: dict[str, pd.DataFrame]) -> list[str]:
    """Which estimator to trust and with what window, computed from the numbers."""
    window = ranking_window(table)
    if window is None:
        return []
    order = ranked(table, window)
    out = []
    for target in TARGETS:
        best = min(order, key=lambda r: r.errors[target].std)
        errors = best.errors[target]
        physical = f"{errors.std_phys:.{FINDING_DIGITS[target]}f} {TARGETS[target]}"
        out.append(f"Best on {target} at window {window}: {best.entry} (σ {errors.std:.3f}, {physical}).")
    out += _verdicts(neighbour_differences(order, predictions))
    out += _variant_findings(order, predictions)
    by_name = {str(r.entry): r for r in order}
    recurrent = [by_name[e] for e in ("lstm", "gru") if e in by_name]
    if recurrent and "mlp" in by_name:
        holds = all(min(r.errors[t].std for r in recurrent) < by_name["mlp"].errors[t].std for t in TARGETS)
        out.append(
            f"A recurrent net beats the windowed feed-forward net on both targets: "
            f"{'holds' if holds else 'does not hold'} ("
            + "; ".join(
                f"{t} σ {min(r.errors[t].std for r in recurrent):.3f} vs {by_name['mlp'].errors[t].std:.3f}"
                for t in TARGETS
            )
            + ")."
        )
    if "mean" in by_name:
        losers = [
            str(r.entry)
            for r in order
            if r.entry != "mean" and any(r.errors[t].std >= by_name["mean"].errors[t].std for t in TARGETS)
        ]
        out.append(
            "Every estimator beats the mean-label baseline on both targets: "
            + ("holds." if not losers else f"does not hold (at or above its σ on a target: {', '.join(losers)}).")
        )
    _, multi = window_table(table)
    for estimator, windows in sorted(multi.items(), key=lambda kv: score(kv[1][max(kv[1])])):
        if estimator == "mean":
            continue
        steps = sorted(windows)
        parts = []
        for target in TARGETS:
            series = [windows[w].errors[target].std for w in steps]
            monotone = all(b <= a for a, b in zip(series, series[1:]))
            parts.append(
                f"{target} {'holds' if monotone else 'does not hold'} "
                f"({', '.join(f'{w}: {s:.3f}' for w, s in zip(steps, series))})"
            )
        out.append(f"Longer windows help {estimator}: " + "; ".join(parts) + ".")
    return out
