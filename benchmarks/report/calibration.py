"""How far to trust each estimator's predictive σ: the calibration table and its findings.

Reads the selected trial's ``nll``, ``z_std`` and ``coverage_<p>`` (``walkbench.harness.metrics``)
from the ranked rows at the ranking window; computes nothing but comparisons with the nominal levels.
"""

from __future__ import annotations

from walkbench.simulation.vocabulary import TARGETS

from .aggregate import CellRow
from .fig_labels import ranked_entries
from .tables import DASH, Table, fmt

#: The band the 95 % interval's observed coverage should fall in.
COVERAGE_95_BAND = (0.93, 0.97)
#: How far above its nominal 68.27 % the one-σ interval may cover before the errors count as heavy-tailed.
HEAVY_TAILS = 0.05


def has_sigma(row: CellRow) -> bool:
    return all(row.errors[t].sigma for t in row.errors)


def calibration_table(rows: list[CellRow]) -> tuple[str, Table] | None:
    """Per entry at the ranking window, per target: the observed coverage of the 68 % and 95 %
    intervals, the NLL and the spread of error / σ; None with nothing ranked or no σ at all."""
    window, entries = ranked_entries(rows)
    if window is None or not any(has_sigma(r) for r in entries):
        return None
    header = ["estimator"]
    for target in TARGETS:
        header += [f"{target} cover 68 %", f"{target} cover 95 %", f"{target} NLL", f"{target} error/σ sd"]
    body = []
    for r in entries:
        line = [str(r.entry)]
        for target in TARGETS:
            sigma = r.errors[target].sigma if target in r.errors else {}
            if not sigma:
                line += ["no σ"] + [DASH] * 3
                continue
            line += [
                fmt(sigma.get("coverage_68"), 3),
                fmt(sigma.get("coverage_95"), 3),
                fmt(sigma.get("nll"), 3),
                fmt(sigma.get("z_std"), 2),
            ]
        body.append(line)
    return f"Calibration of the predictive σ at window {window}", (header, body)


def findings(rows: list[CellRow]) -> list[str]:
    """Sentences on the calibration table's numbers: who holds the 95 % band, whose σ is too narrow or
    too wide, where the tails are heavy, and who scores the best NLL."""
    window, entries = ranked_entries(rows)
    calibrated = [r for r in entries if has_sigma(r)]
    if not calibrated:
        return []
    out = []
    lo, hi = COVERAGE_95_BAND
    outside = [
        (str(r.entry), target, r.errors[target].sigma["coverage_95"])
        for r in calibrated
        for target in r.errors
        if not lo <= r.errors[target].sigma.get("coverage_95", float("nan")) <= hi
    ]
    n = len(calibrated)
    if outside:
        inside = n - len({entry for entry, _, _ in outside})
        listed = ", ".join(f"{entry} {target} {value:.3f}" for entry, target, value in outside)
        out.append(
            f"The 95 % interval covers {lo:.2f}–{hi:.2f} of the test truths for {inside} of {n} estimators with a "
            f"σ at window {window}; outside the band: {listed}."
        )
    else:
        spread = [r.errors[t].sigma["coverage_95"] for r in calibrated for t in r.errors]
        out.append(
            f"The 95 % interval covers {min(spread):.3f}–{max(spread):.3f} of the test truths: within "
            f"{lo:.2f}–{hi:.2f} for all {n} estimators with a σ at window {window}, on both targets."
        )
    heavy = [
        f"{r.entry} ({_coverages_68(r)})"
        for r in calibrated
        if all(r.errors[t].sigma.get("coverage_68", 0.0) > 0.6827 + HEAVY_TAILS for t in r.errors)
    ]
    if heavy:
        out.append(
            "Where σ is set for 95 %, the one-σ interval covers more than its nominal 68 %: the errors have "
            f"heavier tails than a Gaussian (most windows nearly right, a few far off): {', '.join(heavy)}."
        )
    for target in TARGETS:
        scored = [(r.errors[target].sigma["nll"], str(r.entry)) for r in calibrated if target in r.errors]
        if len(scored) > 1:
            best, worst = min(scored), max(scored)
            out.append(
                f"Best {target} NLL: {best[1]} ({best[0]:.3f} nats a window; the worst, {worst[1]}, {worst[0]:.3f})."
            )
    missing = [str(r.entry) for r in entries if not has_sigma(r)]
    if missing:
        out.append(f"No predictive σ, so not scored here: {', '.join(missing)}.")
    return out


def _coverages_68(row: CellRow) -> str:
    return ", ".join(f"{t} {row.errors[t].sigma['coverage_68']:.2f}" for t in row.errors)
