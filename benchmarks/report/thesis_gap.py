"""The gap to the thesis's σ taken apart: physical units, the thesis's test conditions (a contiguous
stretch, a gentler label spread), and the floor that label timing sets (oracle rules).

Reads what a suite wrote beside its cells: ``stretches.parquet`` (``harness.stretches``),
``references.json`` (``harness.references``) and the ``gentle`` shift of ``shifts.parquet``. Every
sentence's numbers come from those files and the cell rows; the thesis's own numbers are its
published ones (``thesis.PUBLISHED``, ``THESIS_LABEL_SIGMA``, ``THESIS_MEAN_LABEL_LOSS``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from walkbench.harness.references import REFERENCES, RULES
from walkbench.harness.shift_runner import SHIFTS_TABLE
from walkbench.harness.stretches import STRETCHES_TABLE, summary
from walkbench.simulation.vocabulary import TARGETS

from . import ranking
from .aggregate import CellDocument, CellRow, finished
from .tables import DASH, Table, fmt
from .thesis import GAP_CELL, PUBLISHED, SPEC

#: The thesis's training labels' σ in physical units: "0.1 σ_s = 0.288°, and 0.1 σ_c = 57.192" N/m (§5.2).
THESIS_LABEL_SIGMA = {"slope": 2.88, "compliance": 571.92}
#: The thesis's validation loss of the average label, per target (§5.3.2 slope, §5.3.1 compliance);
#: their sum is its 1.892.
THESIS_MEAN_LABEL_LOSS = {"slope": 0.298591, "compliance": 3.484551}
#: The test shift of ground gentler than training, nearer the thesis's implied label spread.
GENTLE_SHIFT = "gentle"
#: The cell on segments twice as long (half the boundary crossings a second).
LONG_CELL = "long_segments"
RULE_NAMES = {
    "stance": "the stance foot's segment",
    "last_touched": "the segment a sole touched last",
    "pattern": "last touched, and the terrain's pattern before",
}


@dataclass(frozen=True)
class Conditions:
    """What a suite folder holds for this comparison (each None when the suite did not make it)."""

    stretches: pd.DataFrame | None
    references: dict[str, Any] | None
    gentle: dict[str, dict[str, float]] | None  # cell -> target -> σ (normalised) on the gentle walks


def read(folder: Path) -> Conditions:
    """The stretches, references and gentle-ground tests of a suite folder."""
    stretches = pd.read_parquet(folder / STRETCHES_TABLE) if (folder / STRETCHES_TABLE).is_file() else None
    references = json.loads((folder / REFERENCES).read_text()) if (folder / REFERENCES).is_file() else None
    gentle: dict[str, dict[str, float]] | None = None
    if (folder / SHIFTS_TABLE).is_file():
        shifts = pd.read_parquet(folder / SHIFTS_TABLE)
        part = shifts[(shifts["shift"] == GENTLE_SHIFT) & (shifts["metric"] == "std")]
        if len(part):
            gentle = {}
            for row in part.itertuples():
                gentle.setdefault(str(row.cell), {})[str(row.target)] = float(row.value)
    return Conditions(stretches, references, gentle)


def _unit(target: str) -> str:
    return TARGETS[target]


def our_label_sigma(row: CellRow, target: str) -> float:
    """Our training labels' σ in physical units, as the cell's errors carry it (σ phys / σ)."""
    e = row.errors[target]
    return e.std_phys / e.std


def units_table(rows: list[CellRow]) -> Table | None:
    """Each thesis cell's σ normalised (by its own training σ: ours by ours, the thesis's by its) and in
    physical units, ours beside the thesis's, and the ratio in each."""
    by_name = finished(rows)
    present = [n for n in PUBLISHED if n in by_name]
    if not present:
        return None
    header = ["cell (thesis figure)"]
    for t in TARGETS:
        header += [f"{t} σ ours", "thesis", "ratio", f"ours ({_unit(t)})", f"thesis ({_unit(t)})", "ratio"]
    body = []
    for name in present:
        row, ref = by_name[name], PUBLISHED[name]
        line = [f"{name} (Fig. {ref.figure})"]
        for t in TARGETS:
            e = row.errors.get(t)
            if e is None or t not in ref.sigma:
                line += [DASH] * 6
                continue
            theirs_phys = ref.sigma[t] * THESIS_LABEL_SIGMA[t]
            line += [fmt(e.std), fmt(ref.sigma[t]), fmt(e.std / ref.sigma[t], 2)]
            line += [f"{e.std_phys:.3g}", f"{theirs_phys:.3g}", fmt(e.std_phys / theirs_phys, 2)]
        body.append(line)
    return header, body


def stretch_summaries(conditions: Conditions) -> dict[str, dict[str, dict[str, float]]]:
    """cell -> target -> ``stretches.summary`` against the thesis's σ, with ``n`` and the joins' median."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    if conditions.stretches is None:
        return out
    for (cell, target), part in conditions.stretches.groupby(["cell", "target"], sort=False):
        ref = PUBLISHED.get(str(cell))
        if ref is None or target not in ref.sigma:
            continue
        values = summary(part["sigma"].to_numpy(), ref.sigma[str(target)])
        values.update(n=float(len(part)), joins=float(np.median(part["joins"])))
        out.setdefault(str(cell), {})[str(target)] = values
    return out


def stretch_table(rows: list[CellRow], conditions: Conditions) -> Table | None:
    """Per thesis cell and target: the distribution of σ over contiguous stretches, the thesis's σ and
    the share of stretches at or below it, beside our σ over the evenly spaced test windows."""
    by_cell = stretch_summaries(conditions)
    if not by_cell:
        return None
    by_name = finished(rows)
    header = ["cell (thesis figure)", "target", "stretches", "median", "5th pct", "95th pct", "min", "thesis σ"]
    header += ["share ≤ thesis", "σ over test windows"]
    body = []
    for cell, targets in by_cell.items():
        for target, s in targets.items():
            e = by_name[cell].errors.get(target) if cell in by_name else None
            body.append(
                [f"{cell} (Fig. {PUBLISHED[cell].figure})", target, f"{s['n']:.0f}"]
                + [fmt(s[k]) for k in ("median", "p5", "p95", "min")]
                + [fmt(PUBLISHED[cell].sigma[target]), f"{s['share_below']:.1%}", fmt(e.std) if e else DASH]
            )
    return header, body


def spread_table(conditions: Conditions) -> Table | None:
    """Per target: the mean-label validation loss of our validation walks beside the thesis's, and the
    root-mean-square label deviation from the training mean each implies (physical units)."""
    refs = conditions.references
    if refs is None or "val" not in refs.get("label_spread", {}):
        return None
    header = ["target", "mean-label val loss ours", "thesis", "RMS label deviation ours", "thesis (implied)"]
    header += ["training σ ours", "thesis"]
    body = []
    for target in TARGETS:
        ours = refs["label_spread"]["val"][target]
        implied = math.sqrt(THESIS_MEAN_LABEL_LOSS[target]) * THESIS_LABEL_SIGMA[target]
        unit = _unit(target)
        body.append(
            [
                target,
                fmt(ours["mean_label_loss"]),
                fmt(THESIS_MEAN_LABEL_LOSS[target]),
                f"{ours['rms_phys']:.3g} {unit}",
                f"{implied:.3g} {unit}",
                f"{ours['sigma_phys']:.3g} {unit}",
                f"{THESIS_LABEL_SIGMA[target]:.3g} {unit}",
            ]
        )
    return header, body


def oracle_table(rows: list[CellRow], conditions: Conditions) -> Table | None:
    """The oracle rules' σ overall, far from and near a boundary (reference rows, not estimators, not
    ranked), and the thesis's network on the same test windows where the suite has it."""
    refs = conditions.references
    if refs is None or not refs.get("rules"):
        return None
    header = ["reference (hip label from …)"]
    for t in TARGETS:
        header += [f"{t} σ", "σ far", "σ near"]
    body = []
    for rule in RULES:
        values = refs["rules"].get(rule)
        if values is None:
            continue
        line = [f"oracle: {RULE_NAMES[rule]}"]
        for t in TARGETS:
            line += [fmt(_number(values[t], k)) for k in ("std", "std_far", "std_near")]
        body.append(line)
    row, what = finished(rows).get(GAP_CELL), "the thesis's network"
    if row is None:  # a suite without the thesis's cell: its best estimator at the thesis's window
        order = ranking.ranked(ranking.comparable(rows), SPEC.window)
        row, what = (order[0], "the best-ranked estimator") if order else (None, "")
    if row is not None and all(t in row.errors for t in TARGETS):
        line = [f"{row.entry if row.cell != GAP_CELL else GAP_CELL} ({what}, for comparison)"]
        for t in TARGETS:
            e = row.errors[t]
            line += [fmt(e.std), fmt(e.std_far), fmt(e.std_near)]
        body.append(line)
    return header, body


def _number(values: dict, key: str) -> float:
    """``values[key]`` as a float; NaN where ``references.json`` holds null (a metric with no value)."""
    value = values.get(key)
    return math.nan if value is None else float(value)


def _share_near(docs: dict[str, CellDocument], cell: str, target: str) -> float:
    value = docs[cell].metrics.get("test", {}).get(target, {}).get("share_near") if cell in docs else None
    return float(value) if value is not None else math.nan


def predicted_long_sigma(row: CellRow, share_near: float, target: str, factor: float = 2.0) -> float:
    """σ were the share of windows near a boundary ``factor`` times smaller and each part's σ the same:
    √(s/f · σ near² + (1 − s/f) · σ far²), with ``s`` the share near."""
    e = row.errors[target]
    s = share_near / factor
    return math.sqrt(s * e.std_near**2 + (1 - s) * e.std_far**2)


def long_segment_findings(rows: list[CellRow], docs: dict[str, CellDocument]) -> list[str]:
    """Per target: the network on 8 m segments against what the boundary explanation predicts from
    the network on 4 m ones (half the share of windows near a boundary, each part's σ as it was)."""
    by_name = finished(rows)
    short, long = by_name.get(GAP_CELL), by_name.get(LONG_CELL)
    if short is None or long is None:
        return []
    out = []
    for t in TARGETS:
        if t not in short.errors or t not in long.errors:
            continue
        predicted = predicted_long_sigma(short, _share_near(docs, GAP_CELL, t), t)
        measured = long.errors[t].std
        out.append(
            f"{t} on segments twice as long ({LONG_CELL}): σ {measured:.3f} measured against {predicted:.3f} "
            f"predicted from {GAP_CELL}'s σ far / near "
            f"({short.errors[t].std_far:.3f} / {short.errors[t].std_near:.3f}) "
            f"with half its share of windows near a boundary ({_share_near(docs, GAP_CELL, t):.1%} → "
            f"{_share_near(docs, LONG_CELL, t):.1%} measured); on 4 m segments σ was {short.errors[t].std:.3f}."
        )
    return out


def decomposition(rows: list[CellRow], docs: dict[str, CellDocument], conditions: Conditions) -> list[str]:
    """The gap of the thesis's network at window 30 to the thesis's σ, per target, in measured steps:
    normalisation, test-set composition (a contiguous stretch; the label spread), and what is left
    near boundaries against the oracle floor."""
    row = finished(rows).get(GAP_CELL)
    if row is None:
        return []
    stretches = stretch_summaries(conditions).get(GAP_CELL, {})
    refs = conditions.references or {}
    out = []
    for t, theirs in PUBLISHED[GAP_CELL].sigma.items():
        e = row.errors.get(t)
        if e is None:
            continue
        unit, ours_sigma = _unit(t), our_label_sigma(row, t)
        theirs_phys = theirs * THESIS_LABEL_SIGMA[t]
        norm_ratio, phys_ratio = e.std / theirs, e.std_phys / theirs_phys
        out.append(
            f"{t}, normalisation: {e.std:.3f} against {theirs:.3f} normalised (×{norm_ratio:.2f}) is "
            f"{e.std_phys:.3g} against {theirs_phys:.3g} {unit} in physical units (×{phys_ratio:.2f}): "
            f"our training labels' σ is {ours_sigma:.3g} {unit}, the thesis's {THESIS_LABEL_SIGMA[t]:.3g} {unit}, "
            f"so normalising by each one's own σ alone makes the ratio {norm_ratio / phys_ratio:.2f} "
            "times what it is in physical units."
        )
        s = stretches.get(t)
        if s is not None:
            out.append(
                f"{t}, a contiguous stretch of test samples as the thesis tested on: over {s['n']:.0f} stretches σ has "
                f"median {s['median']:.3f} (5th–95th percentile {s['p5']:.3f}–{s['p95']:.3f}, lowest {s['min']:.3f}); "
                f"{s['share_below']:.1%} of them are at or below the thesis's {theirs:.3f}."
            )
        spread = refs.get("label_spread", {}).get("val", {}).get(t)
        gentle = (conditions.gentle or {}).get(GAP_CELL, {}).get(t)
        if spread is not None:
            implied = math.sqrt(THESIS_MEAN_LABEL_LOSS[t]) * THESIS_LABEL_SIGMA[t]
            line = (
                f"{t}, the label spread: our validation walks' mean-label loss is {spread['mean_label_loss']:.3f} "
                f"(RMS label deviation {spread['rms_phys']:.3g} {unit}) against the thesis's "
                f"{THESIS_MEAN_LABEL_LOSS[t]:.3f} ({implied:.3g} {unit} implied)"
            )
            if gentle is not None:
                line += (
                    f"; on gentler test ground (slopes within ±3°) the network's σ, still normalised by its "
                    f"training σ, is {gentle:.3f} against {e.std:.3f} on its own test walks"
                )
            out.append(line + ".")
        floor = refs.get("rules", {}).get("pattern", {}).get(t)
        if floor is not None and math.isfinite(e.std_far):
            share = _share_near(docs, GAP_CELL, t)
            near = _number(floor, "std_near")
            explained = (share * near**2) / e.std**2 if e.std > 0 else math.nan
            out.append(
                f"{t}, near boundaries: far from one (> 0.5 m) σ is {e.std_far:.3f} "
                f"({'below' if e.std_far < theirs else 'not below'} the thesis's {theirs:.3f}), near one "
                f"{e.std_near:.3f} over {share:.1%} of the windows; the best oracle rule's σ near a boundary is "
                f"{near:.3f}, which accounts for {explained:.1%} of our error variance: the rest of "
                "the near-boundary error is the estimator's, not the label timing's."
            )
            out.append(_left(t, e, theirs, phys_ratio, gentle, explained))
    return out


def _left(target: str, e, theirs: float, phys_ratio: float, gentle: float | None, explained: float) -> str:
    """What the steps above leave of the gap, in physical units, stated as measured."""
    line = f"{target}, what is left: ×{phys_ratio:.2f} in physical units"
    if gentle is not None and gentle < e.std:
        line += f", ×{phys_ratio * gentle / e.std:.2f} on the gentler ground"
    elif gentle is not None:
        line += f", not narrowed by the gentler ground (σ {gentle:.3f} there)"
    if e.std_far < theirs:
        return line + (
            f"; far from a boundary our σ is already below the thesis's whole σ, so the rest lies near "
            f"boundaries, where the label timing accounts for {explained:.1%} of our error variance: "
            "no step measured here explains it."
        )
    return line + f"; far from a boundary our σ ({e.std_far:.3f}) is not below the thesis's {theirs:.3f} either."


def stretch_plan(conditions: Conditions) -> tuple[int, int]:
    """The stretches' length and stride (estimates), as ``stretches.parquet`` records them."""
    frame = conditions.stretches
    if frame is None or frame.empty:
        return 0, 0
    first = frame[(frame["cell"] == frame["cell"].iloc[0]) & (frame["target"] == frame["target"].iloc[0])]
    starts = np.sort(first["start"].to_numpy())
    return int(frame["length"].iloc[0]), int(np.diff(starts).min()) if len(starts) > 1 else 0


def stretch_series(conditions: Conditions, cell: str = GAP_CELL) -> dict[str, np.ndarray]:
    """target -> the stretch σ of ``cell`` (for the figure)."""
    if conditions.stretches is None:
        return {}
    part = conditions.stretches[conditions.stretches["cell"] == cell]
    return {str(t): g["sigma"].to_numpy() for t, g in part.groupby("target", sort=False)}
