"""The robustness matrix: each estimator's test σ under each shift relative to its in-distribution σ.

Reads a suite folder's ``shifts.parquet`` (``walkbench.harness.shift_runner``) and, for the
intervals, the per-window predictions of each cell's in-distribution test and shifted tests. A
ratio's 95 % interval is a percentile bootstrap over whole test walks: the same walks drawn for both
sides of a sensor shift (the same windows, changed sensors), each side's own for a terrain shift
(other walks).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from walkbench.estimators.augment import CHECKS as AUGMENTATION_PARAMS
from walkbench.estimators.augment import RATES as AUGMENTATION_RATES
from walkbench.harness.shift_runner import SHIFTS_TABLE, shifted_predictions
from walkbench.simulation.vocabulary import TARGETS

from .aggregate import CellDocument, CellRow
from .tables import DASH, Table

N_RESAMPLES = 2000
NAN = float("nan")


@dataclass(frozen=True)
class Ratio:
    """σ under a shift over σ in distribution, one estimator and target, with its 95 % interval;
    ``rmse_ratio`` the same for the RMSE (which counts a bias the shift causes, where σ does not);
    ``rmse`` and ``base_rmse`` the two RMSEs themselves (normalised units)."""

    ratio: float
    lo: float
    hi: float
    rmse_ratio: float
    rmse: float = NAN
    base_rmse: float = NAN


@dataclass(frozen=True)
class WalkErrors:
    """One entry's errors for one shift and target, summed per walk (``_moments``: count, sum, sum of
    squares), under the shift and in distribution, with the walks' ids in the same order: what a
    bootstrap over whole walks draws from, and what pairs two entries tested on the same walks."""

    shifted: np.ndarray
    base: np.ndarray
    shifted_walks: np.ndarray
    base_walks: np.ndarray
    paired: bool  # a sensor shift: the same walks on both sides


@dataclass(frozen=True)
class Matrix:
    """Entries (rank order) x shifts (suite order) x targets; ``blind``: entries that read no sensor."""

    entries: list[str]
    shifts: list[tuple[str, str, bool]]  # name, description, terrain
    ratios: dict[tuple[str, str, str], Ratio]  # (entry, shift, target)
    blind: set[str]
    #: (entry, shift, target) -> (coverage of the predictive 95 % interval, NLL), shift "" in distribution;
    #: only the entries with a predictive σ.
    calibration: dict[tuple[str, str, str], tuple[float, float]] = field(default_factory=dict)
    #: (entry, shift, target) -> its errors by walk, for the ratios computed from whole walks.
    walks: dict[tuple[str, str, str], WalkErrors] = field(default_factory=dict)
    #: cell -> its entry's name here, where that is not ``CellRow.entry`` (two cells share that).
    labels: dict[str, str] = field(default_factory=dict)

    def named(self, rows: Sequence[CellRow]) -> dict[str, CellRow]:
        """The finished ``rows`` by the name their cells have here: the entry, or the cell's name
        where two cells share that entry."""
        return by_name(rows, self.labels)

    def coverage(self, entry: str, shift: str, target: str) -> float:
        """The coverage of ``entry``'s 95 % interval under ``shift`` ("" in distribution); NaN: none."""
        found = self.calibration.get((entry, shift, target))
        return found[0] if found is not None else NAN

    def with_sigma(self) -> list[str]:
        """The entries with a predictive σ (a coverage in distribution), in rank order."""
        return [e for e in self.entries if any((e, "", t) in self.calibration for t in TARGETS)]


def by_name(rows: Sequence[CellRow], labels: dict[str, str]) -> dict[str, CellRow]:
    """The finished ``rows`` by their cells' names in ``labels`` (``Matrix.labels``), else by entry."""
    return {labels.get(r.cell, str(r.entry)): r for r in rows if r.ok}


def _errors(frame: pd.DataFrame, target: str) -> np.ndarray:
    return (frame[f"{target}_pred"] - frame[f"{target}_true"]).to_numpy(np.float64)


def ratio_interval(
    shifted: np.ndarray,
    base: np.ndarray,
    *,
    paired: bool,
    walks_shifted: np.ndarray | None = None,
    walks_base: np.ndarray | None = None,
    seed: int = 0,
) -> Ratio:
    """σ(shifted) / σ(base) with a percentile bootstrap interval over whole walks (windows of one
    walk are correlated; resampling them one by one would give too narrow an interval): for a
    ``paired`` test the same walks are drawn for both sides, otherwise each side's walks on their
    own. ``walks_*``: each window's walk (None: every window a walk of its own). No interval with
    fewer than ``MIN_WALKS`` walks on a side."""
    return _ratio(shifted, base, walk_errors(shifted, base, walks_shifted, walks_base, paired=paired), seed)


def walk_errors(
    shifted: np.ndarray,
    base: np.ndarray,
    walks_shifted: np.ndarray | None,
    walks_base: np.ndarray | None,
    *,
    paired: bool,
) -> WalkErrors:
    """The errors ``shifted`` and ``base`` summed per walk (``walks_*``: each window's walk; None:
    every window a walk of its own), with the walks' ids in the same order."""

    def ids(error: np.ndarray, walks: np.ndarray | None) -> np.ndarray:
        return np.arange(error.size) if walks is None else np.unique(np.asarray(walks))

    return WalkErrors(
        _moments(shifted, walks_shifted),
        _moments(base, walks_base),
        ids(shifted, walks_shifted),
        ids(base, walks_base),
        paired=paired,
    )


def _ratio(shifted: np.ndarray, base: np.ndarray, walks: WalkErrors, seed: int = 0) -> Ratio:
    """``ratio_interval`` from the errors and their sums by walk."""
    if shifted.size < 2 or base.size < 2 or base.std() == 0:
        return Ratio(NAN, NAN, NAN, NAN)
    ratio = float(shifted.std() / base.std())
    rmse, base_rmse = float(np.sqrt(np.mean(shifted**2))), float(np.sqrt(np.mean(base**2)))
    absolute = {"rmse_ratio": rmse / base_rmse, "rmse": rmse, "base_rmse": base_rmse}
    draws = walk_draws(walks, seed)
    if draws is None:
        return Ratio(ratio, NAN, NAN, **absolute)
    ratios = resampled_std(walks.shifted, draws[0]) / resampled_std(walks.base, draws[1])
    lo, hi = np.quantile(ratios, [0.025, 0.975])
    return Ratio(ratio, float(lo), float(hi), **absolute)


def walk_draws(walks: WalkErrors, seed: int = 0) -> tuple[np.ndarray, np.ndarray] | None:
    """``N_RESAMPLES`` resamples of the shifted side's walks and of the base side's (the same draw
    for a paired test), (R, W) each; None with fewer than ``MIN_WALKS`` walks on a side, or a paired
    test whose sides hold different numbers of walks."""
    n_shifted, n_base = len(walks.shifted), len(walks.base)
    if min(n_shifted, n_base) < MIN_WALKS or (walks.paired and n_shifted != n_base):
        return None
    rng = np.random.default_rng(seed)
    draw_shifted = rng.integers(0, n_shifted, size=(N_RESAMPLES, n_shifted))
    draw_base = draw_shifted if walks.paired else rng.integers(0, n_base, size=(N_RESAMPLES, n_base))
    return draw_shifted, draw_base


#: Fewest walks a side of a ratio needs for an interval.
MIN_WALKS = 5


def _moments(error: np.ndarray, walks: np.ndarray | None) -> np.ndarray:
    """Per walk (in the order of their sorted ids): count, sum and sum of squares of its errors, (W, 3)."""
    if walks is None:
        return np.stack([np.ones_like(error), error, error**2], axis=1)
    _, index = np.unique(np.asarray(walks), return_inverse=True)
    out = np.zeros((index.max() + 1, 3))
    np.add.at(out, index, np.stack([np.ones_like(error), error, error**2], axis=1))
    return out


def resampled_std(moments: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """The σ of the errors of each resample of walks ``draws`` (R, W) from per-walk ``moments``."""
    total = moments[draws].sum(axis=1)  # (R, 3)
    mean = total[:, 1] / total[:, 0]
    return np.sqrt(np.maximum(total[:, 2] / total[:, 0] - mean**2, 0.0))


def resampled_rmse(moments: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """The RMSE of the errors of each resample of walks ``draws`` (R, W) from per-walk ``moments``."""
    total = moments[draws].sum(axis=1)
    return np.sqrt(total[:, 2] / total[:, 0])


def matrix(
    folder: Path, rows: list[CellRow], docs: dict[str, CellDocument], cell_keys: dict[str, str]
) -> Matrix | None:
    """The robustness matrix of a suite folder; None without ``shifts.parquet``. ``cell_keys``: each
    cell's key in ``suite.json`` (a row of the table from another run's cell is left out). An entry
    is named as the ranking names it, or by its cell where two cells share that name."""
    path = Path(folder) / SHIFTS_TABLE
    if not path.is_file():
        return None
    table = pd.read_parquet(path)
    table = table[table["cell_key"] == table["cell"].map(cell_keys)]
    finished = [r for r in rows if r.ok and r.cell in docs]
    order = sorted(finished, key=lambda r: np.mean([r.errors[t].std for t in r.errors]))
    names = [str(r.entry) for r in order]
    label = {r.cell: (str(r.entry) if names.count(str(r.entry)) == 1 else r.cell) for r in order}
    shifts = list(dict.fromkeys(zip(table["shift"], table["description"], table["terrain"])))
    tests = table[table["key"] != ""].drop_duplicates(["cell", "shift"]).set_index(["cell", "shift"])
    ratios, by_walk = {}, {}
    for row in order:
        base = docs[row.cell].predictions
        for name, _, terrain in shifts:
            if (row.cell, name) not in tests.index:
                continue
            found = tests.loc[(row.cell, name)]
            frame = shifted_predictions(folder, str(found["cell_key"]), str(found["key"]))
            if frame is None:
                continue
            walks_shifted, walks_base = frame["episode"].to_numpy(), base["episode"].to_numpy()
            for target in row.errors:
                shifted, unshifted = _errors(frame, target), _errors(base, target)
                key = (label[row.cell], name, target)
                by_walk[key] = walk_errors(shifted, unshifted, walks_shifted, walks_base, paired=not terrain)
                ratios[key] = _ratio(shifted, unshifted, by_walk[key])
    blind = {label[r.cell] for r in order if "features" in _not_applicable(docs[r.cell])}
    calibration = _calibration(table, order, label)
    entries, described = [label[r.cell] for r in order], [(n, d, bool(t)) for n, d, t in shifts]
    labels = {r.cell: label[r.cell] for r in order if label[r.cell] != str(r.entry)}
    return Matrix(entries, described, ratios, blind, calibration, by_walk, labels)


def _calibration(
    table: pd.DataFrame, order: list[CellRow], label: dict[str, str]
) -> dict[tuple[str, str, str], tuple[float, float]]:
    """(entry, shift, target) -> (coverage_95, nll) of the entries with a predictive σ, in
    distribution (shift "") from their cells' test metrics and under each shift from its table."""
    out: dict[tuple[str, str, str], tuple[float, float]] = {}
    for row in order:
        for target, e in row.errors.items():
            if "coverage_95" in e.sigma:
                out[(label[row.cell], "", target)] = (e.sigma["coverage_95"], e.sigma.get("nll", NAN))
    wanted = table[table["metric"].isin(["coverage_95", "nll"]) & table["cell"].isin(list(label))]
    values = wanted.pivot_table(index=["cell", "shift", "target"], columns="metric", values="value", aggfunc="first")
    for (cell, shift, target), line in values.iterrows():
        coverage = line.get("coverage_95", NAN)
        if (label[str(cell)], "", str(target)) in out and np.isfinite(coverage):
            out[(label[str(cell)], str(shift), str(target))] = (float(coverage), float(line.get("nll", NAN)))
    return out


def _not_applicable(doc: CellDocument) -> list[str]:
    """The spec flags a cell's estimator ignores (``features`` for one that reads no sensor)."""
    return list((doc.metrics.get("estimator") or {}).get("not_applicable") or [])


def _cell(r: Ratio | None) -> str:
    return DASH if r is None or not np.isfinite(r.ratio) else f"{r.ratio:.2f} [{r.lo:.2f}, {r.hi:.2f}]"


def ratio_table(m: Matrix) -> Table:
    """One line per entry: per shift and target, σ ratio [95 % interval]."""
    return _table(m, "σ", _cell)


def rmse_table(m: Matrix) -> Table:
    """One line per entry: per shift and target, the RMSE ratio (a shift's bias shows here)."""
    return _table(m, "RMSE", lambda r: DASH if r is None or not np.isfinite(r.rmse_ratio) else f"{r.rmse_ratio:.2f}")


def absolute_table(m: Matrix) -> Table:
    """One line per entry: its RMSE in distribution, then under each shift (normalised units)."""
    header, body = _table(m, "RMSE", lambda r: DASH if r is None or not np.isfinite(r.rmse) else f"{r.rmse:.3f}")
    header = [header[0], *(f"in distribution: {t} RMSE" for t in TARGETS), *(h.removesuffix(" ×") for h in header[1:])]
    for line, entry in zip(body, m.entries):
        base = [_base_rmse(m, entry, t) for t in TARGETS]
        line[1:1] = [DASH if not np.isfinite(b) else f"{b:.3f}" for b in base]
    return header, body


def coverage_table(m: Matrix) -> Table | None:
    """One line per entry with a predictive σ: the share of test windows whose truth lies in its
    95 % interval, in distribution and under each shift, and the NLL beside it; None when no entry has one."""
    entries = m.with_sigma()
    if not entries:
        return None
    columns = [("", "in distribution")] + [(name, name) for name, _, _ in m.shifts]
    header = ["estimator"] + [f"{title}: {t} cover 95 % / NLL" for _, title in columns for t in TARGETS]

    def cell(entry: str, shift: str, target: str) -> str:
        found = m.calibration.get((entry, shift, target))
        return DASH if found is None else f"{found[0]:.2f} / {found[1]:.2f}"

    body = [[e] + [cell(e, shift, t) for shift, _ in columns for t in TARGETS] for e in entries]
    return header, body


def _base_rmse(m: Matrix, entry: str, target: str) -> float:
    """The entry's in-distribution RMSE, as every ratio of it holds it (NaN where none does)."""
    found = [r.base_rmse for (e, _, t), r in m.ratios.items() if e == entry and t == target]
    return found[0] if found else NAN


def _table(m: Matrix, what: str, cell: Callable[[Ratio | None], str]) -> Table:
    header = ["estimator"] + [f"{name}: {target} {what} ×" for name, _, _ in m.shifts for target in TARGETS]
    body = [
        [entry] + [cell(m.ratios.get((entry, name, target))) for name, _, _ in m.shifts for target in TARGETS]
        for entry in m.entries
    ]
    return header, body


def findings(m: Matrix) -> list[str]:
    """Per shift, the estimator that degrades least and the one that degrades most, by the mean over
    its targets of the σ ratio for a sensor shift and of the RMSE ratio for a terrain shift (on ground
    it never saw, an estimator's errors share a bias that σ leaves out); entries that read no sensor
    are left out of that. For a sensor shift, also those whose intervals reach 1 or below on every
    target. Then the one with the lowest RMSE under the shift, every entry taking part: an estimator
    that degrades little may still be less accurate than one that degrades more."""
    out = []
    for name, description, terrain in m.shifts:
        scored, accurate = [], []
        for entry in m.entries:
            values = [(t, m.ratios[(entry, name, t)]) for t in TARGETS if (entry, name, t) in m.ratios]
            if values and all(np.isfinite([v.rmse for _, v in values])):
                accurate.append((float(np.mean([v.rmse for _, v in values])), entry, values))
            if entry in m.blind:
                continue
            numbers = [v.rmse_ratio if terrain else v.ratio for _, v in values]
            if values and all(np.isfinite(numbers)):
                scored.append((float(np.mean(numbers)), entry, values))
        if len(scored) < 2:
            continue
        scored.sort(key=lambda item: item[0])
        (_, best, best_values), (_, worst, worst_values) = scored[0], scored[-1]
        what = "RMSE" if terrain else "σ"
        sentence = (
            f"{description}: {best} degrades least ({what} {_ratios(best_values, terrain)}), "
            f"{worst} most ({_ratios(worst_values, terrain)})"
        )
        unharmed = [e for _, e, values in scored if all(v.lo <= 1.0 for _, v in values)]
        if unharmed and not terrain:
            sentence += f"; no worse within the interval on either target: {', '.join(unharmed)}"
        if accurate:
            _, top, top_values = min(accurate, key=lambda item: item[0])
            rmse = ", ".join(f"{t} {v.rmse:.3f}" for t, v in top_values)
            sentence += f"; the lowest RMSE under it: {top} ({rmse})"
        out.append(sentence + ".")
    if m.blind:
        out.append(f"Left out of the comparisons of degradation, as they read no sensor: {', '.join(sorted(m.blind))}.")
    return out


#: The suffix of a cell that trains a network with sensor augmentation (``estimators.augment``).
ROBUST = "_robust"


#: The suffix of a cell whose network's sigma widens by the input's novelty alone (``estimators.novelty``).
NOVELTY = "_novelty"
#: The coverage of the 95 % interval a user can still lean on under a shift.
ENOUGH_COVERAGE = 0.85


def coverage_findings(m: Matrix, rows: Sequence[CellRow] = ()) -> list[str]:
    """For each entry with a sibling trained or calibrated otherwise (``lstm_novelty``, ``lstm_robust``):
    the coverage of the 95 % interval in distribution and under each sensor shift, the entry's against
    the sibling's, per target, and what the sibling changed (from its cell's parameters in ``rows``).
    Then the entries (those with a sigma that read sensors) whose interval covers at least
    ``ENOUGH_COVERAGE`` under every sensor shift on every target, or the best one. A sensor shift is
    named only where the two differ by ``CHANGED`` or more."""
    sensor_shifts = [name for name, _, terrain in m.shifts if not terrain]
    params = {name: r.params for name, r in m.named(rows).items()}
    out = []
    for entry in m.entries:
        for sibling in (f"{entry}{NOVELTY}", f"{entry}{ROBUST}"):
            parts = [part for target in TARGETS if (part := _coverage_pair(m, entry, sibling, target, sensor_shifts))]
            if parts:
                changed = _what_changed(params.get(sibling, "{}"))
                out.append(f"Coverage of the 95 % interval, {entry} → {sibling}{changed}: " + "; ".join(parts) + ".")
    worst = {}
    for entry in m.entries:
        if entry in m.blind:
            continue
        values = [m.coverage(entry, name, t) for name in sensor_shifts for t in TARGETS]
        if sensor_shifts and all(np.isfinite(values)):
            worst[entry] = min(values)
    if worst:
        enough = [e for e, v in worst.items() if v >= ENOUGH_COVERAGE]
        if enough:
            listed = ", ".join(f"{e} (lowest {worst[e]:.2f})" for e in enough)
            out.append(f"Covering at least {ENOUGH_COVERAGE:.2f} under every sensor shift, on both targets: {listed}.")
        else:
            best = max(worst, key=lambda e: worst[e])
            out.append(
                f"No estimator's interval covers {ENOUGH_COVERAGE:.2f} under every sensor shift; the closest is "
                f"{best} (its lowest {worst[best]:.2f})."
            )
    return out


#: A change of coverage worth naming.
CHANGED = 0.02


#: Parameters that shape neither a network's estimates nor their errors (only its σ).
SIGMA_ONLY = ("sigma_novelty",)


def cell_params(params: str) -> dict:
    """A cell's parameters from their sorted JSON (``CellRow.params``; {} where unreadable)."""
    try:
        values = json.loads(params or "{}")
    except ValueError:
        return {}
    return values if isinstance(values, dict) else {}


def augmented(values: dict) -> bool:
    """Whether a cell's parameters turn training-time augmentation on."""
    return any(values.get(k) for k in AUGMENTATION_RATES)


def other_params(values: dict) -> dict:
    """A cell's parameters other than augmentation's and the σ's."""
    return {k: v for k, v in values.items() if k not in AUGMENTATION_PARAMS and k not in SIGMA_ONLY}


def _what_changed(params: str) -> str:
    """`` (augmented training, dropout 0.0, σ widened by novelty)`` from a cell's parameters as sorted JSON
    ('' for none): what augmentation and novelty do, then any other parameter the cell sets, as set."""
    values = cell_params(params)
    said = ["augmented training"] if augmented(values) else []
    said += [f"{k} {v}" for k, v in sorted(other_params(values).items())]
    if values.get("sigma_novelty"):
        said.append("σ widened by novelty")
    return f" ({', '.join(said)})" if said else ""


def _coverage_pair(m: Matrix, entry: str, sibling: str, target: str, shifts: list[str]) -> str:
    """``slope in distribution 0.96 → 0.96, dead_force_sensor 0.56 → 0.98`` ('' where either lacks one)."""
    pairs = [(name, m.coverage(entry, name, target), m.coverage(sibling, name, target)) for name in ["", *shifts]]
    if not (np.isfinite(pairs[0][1]) and np.isfinite(pairs[0][2])):
        return ""
    kept = [("in distribution", *pairs[0][1:])] + [
        (name, a, b) for name, a, b in pairs[1:] if np.isfinite(a) and np.isfinite(b) and abs(b - a) >= CHANGED
    ]
    return f"{target} " + ", ".join(f"{name} {a:.2f} → {b:.2f}" for name, a, b in kept)


def _ratios(values: list[tuple[str, Ratio]], rmse: bool = False) -> str:
    return ", ".join(f"{target} ×{v.rmse_ratio if rmse else v.ratio:.2f}" for target, v in values)
