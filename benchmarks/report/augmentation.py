"""What sensor augmentation buys and costs: each network set beside its augmented sibling.

For a network trained both ways (``lstm`` and ``lstm_robust``), its in-distribution σ and its σ
ratio under each sensor shift, plain against augmented; and on other ground, the RMSE ratio of the
two with the 95 % interval of their difference. An augmented cell is set beside the plain cell trained
alike but for the augmentation (its twin: the same estimator, spec, seed and other parameters), and beside
the one its name says (``lstm`` for ``lstm_robust``) where that is another cell, with what else the
augmented cell changes: only the twin's difference is the augmentation's alone. Both were tested on
the same walks, so the difference is bootstrapped over those walks with the same draw for both
networks (and, as for a ratio, each side of a terrain shift drawn on its own): a difference whose
interval straddles 0 is one these walks cannot tell from none. Where a pair was trained at several
seeds, the seeds are also set side by side, with their mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from walkbench.simulation.vocabulary import TARGETS

from .aggregate import CellRow
from .robustness import (
    AUGMENTATION_PARAMS,
    ROBUST,
    Matrix,
    WalkErrors,
    augmented,
    by_name,
    cell_params,
    other_params,
    resampled_rmse,
    resampled_std,
    walk_draws,
)

#: The spec fields of two cells alike but for their seed.
ALIKE = ("estimator", "window", "width", "features", "targets", "label_source", "dataset")
#: The spec fields two cells must share for one to be the other's twin.
SPEC = (*ALIKE, "seed")


@dataclass(frozen=True)
class Gap:
    """The augmented network's ratio minus the plain one's, with a 95 % bootstrap interval."""

    difference: float
    lo: float
    hi: float


def _same_walks(a: WalkErrors, b: WalkErrors) -> bool:
    return np.array_equal(a.shifted_walks, b.shifted_walks) and np.array_equal(a.base_walks, b.base_walks)


def ratio_gap(m: Matrix, plain: str, robust: str, shift: str, target: str, *, rmse: bool, seed: int = 0) -> Gap | None:
    """``robust``'s σ ratio (the RMSE ratio where ``rmse``) under ``shift`` minus ``plain``'s, with
    the interval of a bootstrap over the walks both were tested on; None where either lacks its
    errors by walk, their walks differ, or a side has fewer than ``MIN_WALKS`` walks."""
    found = _gap_draws(m, plain, robust, shift, target, rmse=rmse, seed=seed)
    return None if found is None else _gap(*found)


def _gap(difference: float, resampled: np.ndarray) -> Gap:
    lo, hi = np.quantile(resampled, [0.025, 0.975])
    return Gap(difference, float(lo), float(hi))


def _gap_draws(
    m: Matrix, plain: str, robust: str, shift: str, target: str, *, rmse: bool, seed: int = 0
) -> tuple[float, np.ndarray] | None:
    """``ratio_gap``'s difference and its value on each bootstrap draw of the walks."""
    a, b = m.walks.get((plain, shift, target)), m.walks.get((robust, shift, target))
    if a is None or b is None or not _same_walks(a, b):
        return None
    draws = walk_draws(a, seed)
    if draws is None:
        return None
    stat = resampled_rmse if rmse else resampled_std
    whole = np.arange(len(a.shifted))[None, :], np.arange(len(a.base))[None, :]

    def ratio(e: WalkErrors, shifted: np.ndarray, base: np.ndarray) -> np.ndarray:
        return stat(e.shifted, shifted) / stat(e.base, base)

    return float((ratio(b, *whole) - ratio(a, *whole))[0]), ratio(b, *draws) - ratio(a, *draws)


def _spec(row: CellRow, fields: tuple[str, ...] = SPEC) -> tuple:
    return tuple(getattr(row, f) for f in fields)


def _stripped(values: dict) -> dict:
    """The parameters other than augmentation's."""
    return {k: v for k, v in values.items() if k not in AUGMENTATION_PARAMS}


def pairs(rows: list[CellRow], entries: list[str], labels: dict[str, str] | None = None) -> list[tuple[str, str, str]]:
    """Each augmented entry beside the plain ones it is compared with, as ``(plain, augmented, how)``:
    its twin (a plain cell of the same spec and seed whose parameters are its own but for augmentation's and
    the σ's, the one with its σ where there are several; ``how`` is ''), and the entry its name says
    where that is another plain cell (``how`` names what else the augmented cell sets: ``dropout 0.0``).
    ``labels``: a cell's name among ``entries`` where that is not its entry (``Matrix.labels``)."""
    by_entry = {e: r for e, r in by_name(rows, labels or {}).items() if e in entries}
    values = {e: cell_params(r.params) for e, r in by_entry.items()}
    plain = [e for e in by_entry if not augmented(values[e])]
    out = []
    for entry in entries:
        if entry not in by_entry or not augmented(values[entry]):
            continue
        own = other_params(values[entry])
        twins = [e for e in plain if _spec(by_entry[e]) == _spec(by_entry[entry]) and other_params(values[e]) == own]
        # Twins that differ in their σ alone have the same estimates: the one with the same σ, else the first.
        twins.sort(key=lambda e: _stripped(values[e]) != _stripped(values[entry]))
        out += [(e, entry, "") for e in twins[:1]]
        name = entry.removesuffix(ROBUST) if entry.endswith(ROBUST) else None
        if name in plain and name not in twins[:1]:
            theirs = other_params(values[name])
            changed = [f"{k} {v}" for k, v in sorted(own.items()) if theirs.get(k) != v]
            changed += [f"{k} at its default" for k in sorted(theirs) if k not in own]
            out.append((name, entry, ", ".join(changed)))
    return out


def augmentation_findings(m: Matrix, rows: list[CellRow]) -> list[str]:
    """For each augmented entry and plain one it is compared with (``pairs``): per target, their
    in-distribution σ and σ ratio under each sensor shift, plain against augmented; then, per target,
    the RMSE ratio under each terrain shift, with the interval of the difference (``ratio_gap``)."""
    by_entry = m.named(rows)
    out = []
    for entry, robust, how in pairs(rows, m.entries, m.labels):
        plain_row, robust_row = by_entry[entry], by_entry[robust]
        pair = f"{robust} against {entry}, " + (
            "trained alike but for the augmentation" if not how else f"{robust} also setting {how}"
        )
        parts = []
        for target in TARGETS:
            if target not in plain_row.errors or target not in robust_row.errors:
                continue
            a, b = plain_row.errors[target].std, robust_row.errors[target].std
            shifts = [
                f"{name} ×{m.ratios[(entry, name, target)].ratio:.2f} → ×{m.ratios[(robust, name, target)].ratio:.2f}"
                for name, _, terrain in m.shifts
                if not terrain and (entry, name, target) in m.ratios and (robust, name, target) in m.ratios
            ]
            parts.append(f"{target} σ in distribution {a:.3f} → {b:.3f} ({b / a - 1:+.1%}); " + ", ".join(shifts))
        if parts:
            out.append(f"{pair} (σ ratio to its own in-distribution σ): " + "; ".join(parts) + ".")
        ground = _ground(m, entry, robust)
        if ground:
            out.append(
                f"{pair}, on other ground (RMSE ratio, and the difference with its 95 % "
                f"interval over the same walks): " + "; ".join(ground) + "."
            )
    return out


def _ground(m: Matrix, entry: str, robust: str) -> list[str]:
    """``slope steep ×2.43 → ×2.44 (+0.01 [-0.12, +0.14])`` per target and terrain shift both have."""
    parts = []
    for target in TARGETS:
        said = []
        for name, _, terrain in m.shifts:
            a, b = m.ratios.get((entry, name, target)), m.ratios.get((robust, name, target))
            if not terrain or a is None or b is None or not np.isfinite([a.rmse_ratio, b.rmse_ratio]).all():
                continue
            text = f"{name} ×{a.rmse_ratio:.2f} → ×{b.rmse_ratio:.2f}"
            gap = ratio_gap(m, entry, robust, name, target, rmse=True)
            if gap is not None:
                text += f" ({gap.difference:+.2f} [{gap.lo:+.2f}, {gap.hi:+.2f}])"
            said.append(text)
        if said:
            parts.append(f"{target} " + ", ".join(said))
    return parts


def seed_findings(m: Matrix, rows: list[CellRow]) -> list[str]:
    """Where an augmented network and its twin were each trained at several seeds (cells alike but for
    the seed), the pairs side by side, at each seed and their mean: per target, the augmented network's
    in-distribution σ growth over its twin, and the twin's and its σ ratio under each sensor shift;
    then the RMSE ratio's difference from the twin under each terrain shift, whose interval (over the
    walks, drawn alike for every seed) is that of the mean. One seed's pair can meet a bar the next one
    misses. Pairs at the same seed (cells alike but for their names) are set side by side with none."""
    by_entry = m.named(rows)
    groups: dict[tuple, list[tuple[int, str, str]]] = {}
    for plain, robust, how in pairs(rows, m.entries, m.labels):
        seed = by_entry[robust].seed
        if not how and seed is not None:
            key = (_spec(by_entry[robust], ALIKE), by_entry[robust].params, by_entry[plain].params)
            groups.setdefault(key, []).append((seed, plain, robust))
    out = []
    for members in (sorted(g) for g in groups.values() if len({s for s, _, _ in g}) == len(g) > 1):
        parts = [
            f"{target} " + ", ".join(said)
            for target in TARGETS
            if (said := _sensors_over_seeds(m, by_entry, members, target))
        ]
        ground = _ground_over_seeds(m, members)
        if ground:
            parts.append("on other ground, the RMSE ratio minus the twin's: " + "; ".join(ground))
        if parts:
            seeds = ", ".join(str(s) for s, _, _ in members)
            cells = ", ".join(robust for _, _, robust in members)
            out.append(
                f"{members[0][2]} against {members[0][1]} at seeds {seeds} ({cells}, each beside its twin "
                f"of that seed): " + "; ".join(parts) + "."
            )
    return out


def _listed(values: list[float], form: str, interval: Gap | None = None) -> str:
    """``+2.7%, -1.1%, +6.1% (mean +2.6%)``, the interval of the mean after it where there is one."""
    mean = format(float(np.mean(values)), form)
    if interval is not None:
        mean += f", 95 % interval over these walks [{interval.lo:+.2f}, {interval.hi:+.2f}]"
    return ", ".join(format(v, form) for v in values) + f" (mean {mean})"


def _sensors_over_seeds(
    m: Matrix, by_entry: dict[str, CellRow], members: list[tuple[int, str, str]], target: str
) -> list[str]:
    """The in-distribution σ growth over the twin, then under each sensor shift the twin's σ ratio
    and the augmented network's (each to its own in-distribution σ), by seed."""
    rows = [(by_entry[p], by_entry[r]) for _, p, r in members]
    if any(target not in a.errors or target not in b.errors for a, b in rows):
        return []
    growth = [b.errors[target].std / a.errors[target].std - 1 for a, b in rows]
    said = ["σ in distribution over the twin's " + _listed(growth, "+.1%")]
    for name, _, terrain in m.shifts:
        found = [(m.ratios.get((p, name, target)), m.ratios.get((r, name, target))) for _, p, r in members]
        ratios = [(a.ratio, b.ratio) for a, b in found if a is not None and b is not None]
        if terrain or len(ratios) < len(members) or not np.isfinite(ratios).all():
            continue
        twin, own = np.mean(ratios, axis=0)
        each = ", ".join(f"×{a:.2f} → ×{b:.2f}" for a, b in ratios)
        said.append(f"{name} {each} (mean ×{twin:.2f} → ×{own:.2f})")
    if len(said) > 1:
        said[1] = "σ ratio to its own in-distribution σ, twin → augmented: " + said[1]
    return said


def _ground_over_seeds(m: Matrix, members: list[tuple[int, str, str]]) -> list[str]:
    """``slope steep +0.16, -0.05, +0.02 (mean +0.04, 95 % interval over these walks [-0.10, +0.18])``
    per target and terrain shift: the interval is the mean's over draws of the walks, where every pair
    has its errors by walk and the same walks."""
    parts = []
    for target in TARGETS:
        said = []
        for name, _, terrain in m.shifts:
            found = [(m.ratios.get((p, name, target)), m.ratios.get((r, name, target))) for _, p, r in members]
            differences = [b.rmse_ratio - a.rmse_ratio for a, b in found if a is not None and b is not None]
            if not terrain or len(differences) < len(members) or not np.isfinite(differences).all():
                continue
            draws = [_gap_draws(m, p, r, name, target, rmse=True) for _, p, r in members]
            resampled = [d[1] for d in draws if d is not None]
            # Every pair has its walks (each pair's own two alike); the pairs' walks alike too.
            alike = len(resampled) == len(members) and all(
                _same_walks(m.walks[(members[0][1], name, target)], m.walks[(p, name, target)]) for _, p, _ in members
            )
            interval = _gap(float(np.mean(differences)), np.mean(resampled, axis=0)) if alike else None
            said.append(f"{name} " + _listed(differences, "+.2f", interval))
        if said:
            parts.append(f"{target} " + ", ".join(said))
    return parts
