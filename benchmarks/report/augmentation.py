"""What sensor augmentation buys and costs: each network set beside its augmented sibling.

For a network trained both ways (``lstm`` and ``lstm_robust``), its in-distribution σ and its σ
ratio under each sensor shift, plain against augmented; and on other ground, the RMSE ratio of the
two with the 95 % interval of their difference. Both were tested on the same walks, so the
difference is bootstrapped over those walks with the same draw for both networks (and, as for a
ratio, each side of a terrain shift drawn on its own): a difference whose interval straddles 0 is
one these walks cannot tell from none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from walkbench.simulation.vocabulary import TARGETS

from .aggregate import CellRow
from .robustness import ROBUST, Matrix, WalkErrors, resampled_rmse, resampled_std, walk_draws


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

    difference = float((ratio(b, *whole) - ratio(a, *whole))[0])
    resampled = ratio(b, *draws) - ratio(a, *draws)
    lo, hi = np.quantile(resampled, [0.025, 0.975])
    return Gap(difference, float(lo), float(hi))


def augmentation_findings(m: Matrix, rows: list[CellRow]) -> list[str]:
    """For each entry with an augmented sibling: per target, its in-distribution σ and its σ ratio
    under each sensor shift, plain against augmented; then, per target, the RMSE ratio under each
    terrain shift, plain against augmented, with the interval of the difference (``ratio_gap``)."""
    by_entry = {str(r.entry): r for r in rows if r.ok}
    out = []
    for entry in m.entries:
        robust = f"{entry}{ROBUST}"
        if robust not in m.entries or entry not in by_entry or robust not in by_entry:
            continue
        plain_row, robust_row = by_entry[entry], by_entry[robust]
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
            out.append(f"{robust} against {entry} (σ ratio to its own in-distribution σ): " + "; ".join(parts) + ".")
        ground = _ground(m, entry, robust)
        if ground:
            out.append(
                f"{robust} against {entry} on other ground (RMSE ratio, and the difference with its 95 % "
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
