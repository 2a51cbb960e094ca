"""The report's tables as (header, body) of strings: the cells, the ranking and σ against window.

Each function formats rows that ``aggregate`` and ``ranking`` computed; nothing here computes a
number beyond a mean of trials. ``render`` turns a table into markdown or HTML.
"""

from __future__ import annotations

import math

import numpy as np

from walkbench.simulation.vocabulary import TARGETS, physical_unit

from . import online, ranking
from .aggregate import CellDocument, CellRow

#: A table: its header and its rows, every cell a string.
Table = tuple[list[str], list[list[str]]]

#: Decimals of a physical σ in the tables, per target in TARGETS' order (degrees, then N/m).
PHYSICAL_DIGITS: dict[str, int] = dict(zip(TARGETS, (3, 1)))

DASH = "–"
#: The column of what a trial costs: its fit() and its predictions on the test and validation windows.
TRIAL_SECONDS = "s/trial (fit + test)"


def trial_seconds_column(rows: list[CellRow]) -> str:
    """The cost column's name: fit and test, or "fit s/trial" where a cell was run before its
    predictions were timed (its figure then counts the fit alone)."""
    timed = all(not math.isnan(r.test_seconds) for r in rows if r.ok)
    return TRIAL_SECONDS if timed else "fit s/trial"


def fmt(value: float | None, digits: int = 4) -> str:
    """A number as the tables print it: "–" for none or not finite, thousands separators for an
    integer count above 100, else ``digits`` decimals."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return DASH
    if isinstance(value, (int, np.integer)) or (isinstance(value, float) and value.is_integer() and abs(value) > 100):
        return f"{int(value):,}"
    return f"{value:.{digits}f}"


def _text(value: object) -> str:
    return "" if value is None else str(value)


def cells_table(rows: list[CellRow]) -> Table:
    """Every cell: its spec, validation losses, each target's test errors, size, cost and status."""
    # The label source is shown only where a cell labels by something other than the hip's segment.
    spec: tuple[str, ...] = ("estimator", "window", "width", "features", "targets")
    if any((r.label_source or "hip") != "hip" for r in rows):
        spec += ("label_source",)
    header = ["cell", *(SPEC_COLUMNS.get(k, k) for k in spec), "val loss min", "val loss mean [95% CI]"]
    for target in TARGETS:
        header += [f"{target} μ", f"{target} σ", f"{target} σ ({physical_unit(target)})"]
    header += ["params", trial_seconds_column(rows), "status"]
    body = []
    for r in rows:
        if not r.ok:
            named = [r.cell] + [_text(_spec_value(r, k)) for k in spec]
            body.append(named + [DASH] * (len(header) - len(named) - 1) + [f"{r.status}: {r.note}"])
            continue
        lo, hi = r.val_ci
        cells = [r.cell] + [_text(_spec_value(r, k)) for k in spec]
        cells += [fmt(r.val_min), f"{fmt(r.val_mean)} [{fmt(lo)}, {fmt(hi)}]"]
        for target in TARGETS:
            t = r.errors.get(target)
            cells += [fmt(t.mean), fmt(t.std), fmt(t.std_phys, PHYSICAL_DIGITS[target])] if t else [DASH] * 3
        cells += [fmt(r.n_params), fmt(r.trial_seconds, 1), "ok"]
        body.append(cells)
    return header, body


#: A spec field's column where the table names it as the suite key does.
SPEC_COLUMNS = {"label_source": "label"}


def _spec_value(row: CellRow, key: str) -> object:
    """A cell's spec value for the table (a cell made before labels had a source used the hip's)."""
    value = getattr(row, key)
    return (value or "hip") if key == "label_source" else value


def ranking_table(rows: list[CellRow], docs: dict[str, CellDocument]) -> tuple[str, Table] | None:
    """The estimators ranked at the shared window, with its title; None with nothing to rank."""
    table = ranking.comparable(rows)
    window = ranking.ranking_window(table)
    if window is None:
        return None
    header = ["rank", "estimator", "mean σ"]
    for target in TARGETS:
        header += [f"{target} σ", f"{target} σ ({physical_unit(target)})", f"{target} σ, trials' mean [95% CI]"]
    header += [f"σ far / near {target}" for target in TARGETS]
    header += ["val loss min", "trials", "params", trial_seconds_column(rows), "predict µs/window"]
    header += ["update p50 (online mode)"] + [f"{target} delay median" for target in TARGETS]
    body = []
    for k, r in enumerate(ranking.ranked(table, window), start=1):
        line = [str(k), str(r.entry), fmt(ranking.score(r))]
        for target in TARGETS:
            t = r.errors[target]
            lo, hi = t.std_ci
            trials = float(np.mean(t.std_trials)) if t.std_trials else float("nan")
            line += [
                fmt(t.std),
                fmt(t.std_phys, PHYSICAL_DIGITS[target]),
                f"{fmt(trials)} [{fmt(lo)}, {fmt(hi)}]",
            ]
        line += [f"{fmt(r.errors[t].std_far, 3)} / {fmt(r.errors[t].std_near, 3)}" for t in TARGETS]
        predict = docs[r.cell].metrics.get("predict_us_per_window")
        line += [
            fmt(r.val_min),
            str(len(r.val_trials)),
            fmt(r.n_params) if r.n_params else DASH,
            fmt(r.trial_seconds, 1),
            f"{predict:,.0f}" if predict is not None else DASH,
        ]
        found = online.summary(docs[r.cell].metrics)
        line += [online.latency_text(found)] + [online.delay_text(found, t) for t in TARGETS]
        body.append(line)
    return f"Estimators ranked at window {window}", (header, body)


def online_modes_table(rows: list[CellRow], docs: dict[str, CellDocument]) -> tuple[str, Table] | None:
    """Every streaming mode of each estimator ranked at the shared window, on the same test walks:
    update latency, the dense estimates' σ and the detection delays (a suite of one estimator, as the
    thesis's: its cell at the default window); None without online metrics."""
    table = ranking.comparable(rows)
    window = ranking.ranking_window(table)
    if window is None and any(ranking.DEFAULT.window in windows for windows in table.values()):
        window = ranking.DEFAULT.window
    if window is None:
        return None
    header = ["estimator", "mode", "update p50 / p99 (µs)", "share of 33 ms"]
    header += [f"{target} σ" for target in TARGETS] + [f"{target} delay median / p90 (s)" for target in TARGETS]
    header += [f"{target} cover 95 %" for target in TARGETS]
    body = []
    for r in ranking.ranked(table, window):
        for found in online.modes(docs[r.cell].metrics):
            latency = found.part.latency_us
            p50, p99 = latency.get("p50"), latency.get("p99")
            line = [str(r.entry), found.mode, f"{_microseconds(p50)} / {_microseconds(p99)}"]
            line.append(f"{100 * p50 / found.budget_us:.2g} %" if p50 is not None else DASH)
            line += [fmt(found.part.std.get(target)) for target in TARGETS]
            for target in TARGETS:
                delays = found.part.detection_delay_s.get(target) or {}
                median, p90 = delays.get("median"), delays.get("p90")
                line.append(f"{fmt(median, 2)} / {fmt(p90, 2)}" if median is not None else DASH)
            line += [fmt(found.part.coverage_95.get(target), 3) for target in TARGETS]
            body.append(line)
    if not body:
        return None
    return f"Online at window {window}: every streaming mode on the same test walks", (header, body)


def _microseconds(value: float | None) -> str:
    """A latency: whole µs from 100 on (with thousands separators), one decimal below."""
    if value is None or not math.isfinite(value):
        return DASH
    return f"{value:,.0f}" if value >= 100 else f"{value:.1f}"


def window_table(rows: list[CellRow]) -> Table | None:
    """σ per target at each window, for the estimators run at two windows or more; None without."""
    windows, multi = ranking.window_table(ranking.comparable(rows))
    if not multi:
        return None
    header = ["estimator"] + [f"{t} σ @ {w}" for t in TARGETS for w in windows]
    body = [
        [name] + [fmt(cells[w].errors[t].std, 3) if w in cells else DASH for t in TARGETS for w in windows]
        for name, cells in sorted(multi.items(), key=lambda kv: ranking.score(kv[1][max(kv[1])]))
    ]
    return header, body
