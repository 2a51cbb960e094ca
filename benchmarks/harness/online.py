"""Online metrics: how an estimate followed the walk sample by sample, as pure functions of arrays.

A test split's samples lie walk after walk (``walk_starts`` ``(W + 1,)``, the offset of each walk
and the total); the estimates are dense, one a sample ``(N,)``, NaN where an estimator had none yet
(an ``exact`` streamer before its window fills). A segment boundary is a change of the label's
segment inside a walk, at the first sample on the new segment: for the ``hip`` label the meta column
``segment`` (the hip crossed it there), for the ``stance`` label a change of the stance foot's
labels (``label_segments``: the foot's segment changed there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import metrics

#: An estimate has detected a boundary once it is within this fraction of the label's jump of the new label ...
DETECTION_TOLERANCE = 0.25
#: ... and stays within it for this long (s).
DETECTION_HOLD_S = 0.5
#: Boundaries whose label jumps by less than this (normalised units, i.e. label sigmas) are left out.
MIN_JUMP = 0.1
#: The bins of time since the last boundary (s) the error sigma is given in.
SINCE_BOUNDARY_EDGES_S = np.round(np.arange(0.0, 2.0001, 0.1), 10)
#: One sample's time at 30 Hz (µs): what an update's latency is set against.
BUDGET_US = 1e6 / 30


def label_segments(labels: np.ndarray) -> np.ndarray:
    """A segment index a sample ``(N,)`` from labels ``(N, T)``: it grows where any label changes.

    The stance foot's labels change exactly where the foot's segment does (two neighbouring
    segments with the same slope and stiffness would count as one, and have no jump to detect)."""
    labels = np.asarray(labels)
    if len(labels) == 0:
        return np.zeros(0, dtype=np.int64)
    changes = np.any(np.diff(labels.reshape(len(labels), -1), axis=0) != 0, axis=1)
    return np.concatenate([[0], np.cumsum(changes)]).astype(np.int64)


@dataclass(frozen=True)
class DetectionDelays:
    """One target's detection delays over the boundaries of the test walks (s): ``median`` and ``p90``
    (None without a boundary), ``censored`` how many never settled before the next boundary or the
    walk's end (counted at that time), ``n_boundaries`` those counted, ``n_left_out`` those whose
    label jumped by less than ``MIN_JUMP``."""

    median: float | None
    p90: float | None
    censored: int
    n_boundaries: int
    n_left_out: int

    def to_document(self) -> dict[str, float | int | None]:
        return {
            "median": self.median,
            "p90": self.p90,
            "censored": self.censored,
            "n_boundaries": self.n_boundaries,
            "n_left_out": self.n_left_out,
        }


def boundaries(segment: np.ndarray, walk_starts: np.ndarray) -> list[tuple[int, int, int]]:
    """``(walk_start, first sample on the new segment, end)`` of every boundary: ``end`` is the next
    boundary's first sample or the walk's end (exclusive). ``segment`` ``(N,)``."""
    segment = np.asarray(segment)
    out = []
    for start, stop in zip(walk_starts[:-1], walk_starts[1:]):
        changes = (np.flatnonzero(np.diff(segment[start:stop]) != 0) + 1 + start).tolist()
        ends = [*changes[1:], int(stop)]
        out += [(int(start), first, end) for first, end in zip(changes, ends)]
    return out


def _sample_period(t: np.ndarray) -> float:
    steps = np.diff(np.asarray(t, dtype=np.float64))
    steps = steps[steps > 0]
    return float(np.median(steps)) if steps.size else math.nan


def detection_delays(
    t: np.ndarray,
    estimate: np.ndarray,
    label: np.ndarray,
    segment: np.ndarray,
    walk_starts: np.ndarray,
    *,
    tolerance: float = DETECTION_TOLERANCE,
    hold_s: float = DETECTION_HOLD_S,
    min_jump: float = MIN_JUMP,
) -> DetectionDelays:
    """How long after the hip crosses each boundary the estimate settles on the new label.

    ``t`` ``(N,)`` s, ``estimate`` and ``label`` ``(N,)`` normalised, ``segment`` ``(N,)``. The jump
    is the label at the boundary's last sample before the next boundary (the value the new segment
    settles to) minus the label just before the boundary. The delay is from the first sample on the
    new segment to the first sample from which the estimate stays within ``tolerance * |jump|`` of
    the new label for ``hold_s``; NaN estimates are never within. One that never settles before the
    next boundary (or the walk's end) counts at that time and in ``censored``.
    """
    t = np.asarray(t, dtype=np.float64)
    estimate = np.asarray(estimate, dtype=np.float64)
    label = np.asarray(label, dtype=np.float64)
    period = _sample_period(t)
    # Samples spanning ``hold_s``: from the first to the last of them at least hold_s passes.
    hold = max(1, int(math.ceil(hold_s / period - 1e-9)) + 1) if math.isfinite(period) else 1
    delays, censored, left_out = [], 0, 0
    for _, first, end in boundaries(segment, walk_starts):
        new = label[end - 1]
        jump = new - label[first - 1]
        if not abs(jump) >= min_jump:
            left_out += 1
            continue
        within = np.abs(estimate[first:end] - new) <= tolerance * abs(jump)  # NaN compares False
        settled = (
            np.flatnonzero(np.lib.stride_tricks.sliding_window_view(within, hold).all(axis=1))
            if within.size >= hold
            else np.zeros(0, dtype=np.int64)
        )
        if settled.size:
            delays.append(t[first + settled[0]] - t[first])
        else:
            censored += 1
            delays.append(t[end - 1] - t[first] + period)  # the whole time to the next boundary / walk end
    if not delays:
        return DetectionDelays(None, None, 0, 0, left_out)
    values = np.asarray(delays)
    return DetectionDelays(float(np.median(values)), float(np.percentile(values, 90)), censored, len(delays), left_out)


def time_since_boundary(t: np.ndarray, segment: np.ndarray, walk_starts: np.ndarray) -> np.ndarray:
    """Seconds since the walk's last boundary, ``(N,)``, at the middle of each sample's period (half
    a period after the sample: at 30 Hz every third sample lies exactly on a 0.1 s bin edge, where
    rounding alone would pick its bin; so each 0.1 s bin holds three samples); NaN before a walk's
    first boundary."""
    t = np.asarray(t, dtype=np.float64)
    half = _sample_period(t) / 2
    since = np.full(t.shape, np.nan)
    for _, first, end in boundaries(segment, walk_starts):
        since[first:end] = t[first:end] - t[first] + half
    return since


def std_by_time_since_boundary(
    error: np.ndarray, since: np.ndarray, edges: np.ndarray = SINCE_BOUNDARY_EDGES_S
) -> np.ndarray:
    """Error sigma ``(len(edges) - 1,)`` in bins of time since the last boundary ``since`` ``(N,)`` s,
    over the finite errors ``(N,)`` (NaN where a bin is empty)."""
    error, since = np.asarray(error, dtype=np.float64), np.asarray(since, dtype=np.float64)
    keep = np.isfinite(error) & np.isfinite(since)
    return metrics.binned_std(error[keep], since[keep], edges)


def finite_std(error: np.ndarray) -> float:
    """Sigma of the finite errors ``(N,)`` (NaN when none is)."""
    error = np.asarray(error, dtype=np.float64)
    return metrics.error_summary(error[np.isfinite(error)])["std"]


def coverage_95(error: np.ndarray, std: np.ndarray) -> float | None:
    """The share of the samples with an estimate and a sigma (both finite) whose error lies within
    1.96 sigma; None when no sample has both."""
    from .metrics import Z_95

    error, std = np.asarray(error, dtype=np.float64), np.asarray(std, dtype=np.float64)
    both = np.isfinite(error) & np.isfinite(std)
    if not both.any():
        return None
    return float(np.mean(np.abs(error[both]) <= Z_95 * std[both]))


def latency_summary(times_us: np.ndarray) -> dict[str, float | None]:
    """``p50`` and ``p99`` of update times ``(n,)`` in microseconds."""
    times = np.asarray(times_us, dtype=np.float64)
    return {"p50": float(np.percentile(times, 50)), "p99": float(np.percentile(times, 99))}
