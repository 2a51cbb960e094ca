"""The online part of a cell's run, as the report shows it: its first streaming mode's latency set
against the 30 Hz budget, its detection delays, and its error sigma against the time since the last
segment boundary. A run made before ``metrics.json`` had ``online`` (or whose streamer raised)
reads as None here and prints as "n/a"."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from walkbench.harness.records import OnlineMode, OnlineResult
from walkbench.simulation.vocabulary import TARGETS

from ..harness.online import BUDGET_US  # one sample's time at 30 Hz, for runs that did not record theirs
from .aggregate import BoundarySeries, CellDocument, CellRow

#: What a report prints for an online metric a run does not have.
NOT_AVAILABLE = "n/a"


@dataclass(frozen=True)
class OnlineSummary:
    """A run's first online mode (the one its estimator lists first) and what it measured there."""

    mode: str
    part: OnlineMode
    budget_us: float


def modes(document: dict[str, Any]) -> list[OnlineSummary]:
    """Every mode of a ``metrics.json``'s ``online``, its estimator's first first; empty where it has none."""
    raw = document.get("online")
    if not isinstance(raw, dict):
        return []
    result = OnlineResult.from_document(raw)
    budget = result.budget_us if np.isfinite(result.budget_us) else BUDGET_US
    return [OnlineSummary(mode, result.by_mode[mode], budget) for mode in result.modes if mode in result.by_mode]


def summary(document: dict[str, Any]) -> OnlineSummary | None:
    """The first mode of a ``metrics.json``'s ``online``; None where it has none."""
    found = modes(document)
    return found[0] if found else None


def latency_text(found: OnlineSummary | None) -> str:
    """``"0.07 ms (0.21 % of 33 ms), exact"``: the median update against the budget, and the mode."""
    p50 = found.part.latency_us.get("p50") if found else None
    if found is None or p50 is None:
        return NOT_AVAILABLE
    share = 100 * p50 / found.budget_us  # three and two significant digits: a mean's 7 µs stays readable
    return f"{p50 / 1e3:.3g} ms ({share:.2g} % of {found.budget_us / 1e3:.0f} ms), {found.mode}"


def delay_text(found: OnlineSummary | None, target: str) -> str:
    """The median detection delay of ``target`` in seconds, with how many boundaries never settled."""
    delays = found.part.detection_delay_s.get(target) if found else None
    if not delays or delays.get("median") is None:
        return NOT_AVAILABLE
    censored = f", {delays['censored']}/{delays['n_boundaries']} unsettled" if delays.get("censored") else ""
    return f"{delays['median']:.2f} s{censored}"


def since_boundary_series(labelled: list[tuple[str, CellRow]], docs: dict[str, CellDocument]) -> BoundarySeries:
    """target -> {label: (bin centres s, error sigma)} from each labelled cell's first online mode
    (a cell without online metrics draws no line)."""
    out: BoundarySeries = {t: {} for t in TARGETS}
    for label, row in labelled:
        found = summary(docs[row.cell].metrics)
        if found is None:
            continue
        series = found.part.std_by_time_since_boundary
        edges = np.asarray(series.get("edges_s") or [], dtype=np.float64)
        if edges.size < 2:
            continue
        centres = (edges[:-1] + edges[1:]) / 2
        for target in TARGETS:
            if target in series:
                sigma = np.array([np.nan if v is None else v for v in series[target]], dtype=np.float64)
                out[target][f"{label}, {found.mode}"] = (centres, sigma)
    return out
