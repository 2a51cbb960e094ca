"""The words on the figures: a cell's title, a legend entry's label, and the order entries are drawn in.

A suite names a grid's cells after their varying keys (``windows[window=3,estimator=gru]``); a figure
says the same thing the way a paper would ("GRU, window 3"). Entries are keyed by the cell, not the
estimator, so two cells of one estimator (an LSTM trained two ways) stay two entries.
"""

from __future__ import annotations

from . import ranking
from .aggregate import CellRow

#: How a figure names an estimator; an estimator not listed (a plugin) is named as registered.
ESTIMATOR_NAMES: dict[str, str] = {
    "lstm": "LSTM",
    "gru": "GRU",
    "mlp": "MLP",
    "ekf": "EKF",
    "svm": "SVM",
    "mean": "mean label",
    "tcn": "TCN",
    "rocket": "MiniRocket",
}

#: How a figure says one varying key of a grid cell; a key not listed reads "key value".
KEY_PHRASES: dict[str, str] = {
    "window": "window {}",
    "width": "width {}",
    "features": "{} features",
    "targets": "{} targets",
    "label": "{} labels",
}


def estimator_name(estimator: str | None) -> str:
    """``"lstm"`` -> ``"LSTM"``; an unknown name is returned as it is ("" for None)."""
    if estimator is None:
        return ""
    return ESTIMATOR_NAMES.get(estimator, estimator)


def parse_cell_name(name: str) -> tuple[str, dict[str, str]]:
    """A suite cell's name split into its table's name and its grid keys:
    ``"windows[window=3,estimator=gru]"`` -> ``("windows", {"window": "3", "estimator": "gru"})``."""
    base, bracket, rest = name.partition("[")
    if not bracket or not rest.endswith("]"):
        return name, {}
    keys: dict[str, str] = {}
    for part in rest[:-1].split(","):
        key, equals, value = part.partition("=")
        if not equals:
            return name, {}  # not a grid cell's name after all: keep it whole
        keys[key.strip()] = value.strip()
    return base, keys


def _phrase(key: str, value: str) -> str:
    return KEY_PHRASES.get(key, key.replace("_", " ") + " {}").format(value)


def _words(base: str) -> str:
    """A table's name as words, an estimator's name among them written as a figure names it."""
    return " ".join(ESTIMATOR_NAMES.get(word, word) for word in base.split("_") if word)


def cell_title(name: str, row: CellRow | None = None) -> str:
    """A cell's title for a figure, from its name and (for a grid over estimators) its spec's window:
    ``window[window=15]`` -> "window 15", ``window30[estimator=lstm]`` -> "LSTM, window 30",
    ``separate_slope`` -> "separate slope", ``lstm_tuned`` -> "LSTM tuned"."""
    base, keys = parse_cell_name(name)
    if not keys:
        return _words(base)
    if "estimator" not in keys:
        return ", ".join(_phrase(k, v) for k, v in keys.items())
    window = keys.get("window") or (str(row.window) if row is not None and row.window is not None else None)
    parts = [estimator_name(keys["estimator"])] + ([_phrase("window", window)] if window is not None else [])
    parts += [_phrase(k, v) for k, v in keys.items() if k not in ("estimator", "window")]
    return ", ".join(parts)


def entry_label(row: CellRow) -> str:
    """What a legend, a panel or a tick calls one entry of a comparison (``CellRow.entry``, as the
    ranking table names it): the estimator's name, or, for a cell that sets hyperparameters of its
    own, its title (``lstm_tuned`` reads "LSTM tuned" beside "LSTM"; a grid's variant
    ``tuned[estimator=lstm]`` "LSTM tuned" too)."""
    if row.entry == row.estimator:
        return estimator_name(row.estimator)
    base, keys = parse_cell_name(row.cell)
    if "estimator" in keys:
        return f"{estimator_name(row.estimator)} {_words(base)}"
    return cell_title(row.cell, row)


def ranked_entries(rows: list[CellRow]) -> tuple[int | None, list[CellRow]]:
    """The ranking window and its entries best first: exactly the rows of ``ranking.ranked``, so the
    figures and the ranking table show the same cells; ``(None, [])`` when the suite has no ranking."""
    table = ranking.comparable(rows)
    window = ranking.ranking_window(table)
    if window is None:
        return None, []
    return window, ranking.ranked(table, window)


def boundary_lines(rows: list[CellRow]) -> list[tuple[str, CellRow]]:
    """The labelled lines of the error-against-boundary figure: with a ranking, one per entry at the
    ranking window, in rank order (a line per cell would hide each other); otherwise one per finished
    cell, in the suite's order, titled."""
    window, entries = ranked_entries(rows)
    if window is not None:
        return [(entry_label(r), r) for r in entries]
    return [(cell_title(r.cell, r), r) for r in rows if r.ok]


def online_lines(rows: list[CellRow]) -> list[tuple[str, CellRow]]:
    """The labelled lines of the error-after-a-boundary figure (online metrics, at the default window):
    with a ranking at that window, its entries in rank order; otherwise each entry's comparable cell
    there."""
    window, entries = ranked_entries(rows)
    if window == ranking.DEFAULT.window:
        return [(entry_label(r), r) for r in entries]
    table = ranking.comparable(rows)
    return [
        (entry_label(w[ranking.DEFAULT.window]), w[ranking.DEFAULT.window])
        for w in table.values()
        if ranking.DEFAULT.window in w
    ]


def sweep_lines(rows: list[CellRow]) -> list[tuple[str, dict[int, CellRow]]]:
    """The lines of σ against window, as (label, window -> row): one per entry of the ranking's table
    (``ranking.comparable``) run at two windows or more, in rank order at the ranking window, a line
    with no cell there after the rest."""
    table = ranking.comparable(rows)
    window, entries = ranked_entries(rows)
    rank = {r.cell: k for k, r in enumerate(entries)}

    def place(windows: dict[int, CellRow]) -> int:
        row = windows.get(window) if window is not None else None
        return rank.get(row.cell, len(rank)) if row is not None else len(rank)

    lines = [(entry_label(next(iter(w.values()))), w) for w in table.values() if len(w) >= 2]
    return sorted(lines, key=lambda line: place(line[1]))


def entry_colours(labels: list[str]) -> dict[str, str]:
    """One colour per label, by its place in ``labels`` (the rank order), so an entry has the same
    colour on every figure of a report."""
    return {label: f"C{k % 10}" for k, label in enumerate(labels)}
