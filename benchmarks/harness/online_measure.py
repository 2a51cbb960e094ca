"""The selected model streamed over the test walks, in each of its ``stream_modes``: ``metrics.json``'s
``online``.

Per mode: the latency of one ``update`` on one thread, timed on the first test walk; and dense
estimates, one a sample of every test walk, from which ``online`` computes the detection delays,
the error sigma against the time since the last boundary, and how often the predictive sigma's
95 % interval holds the truth. ``exact`` estimates are ``predict`` on
every window of every walk, in chunks (the conformance suite checks that the exact streamer gives
``predict``'s estimate); any other mode runs its streamer over each walk from ``reset()``.
"""

from __future__ import annotations

import numpy as np

from walkbench.estimators.calling import predict_with_sigma
from walkbench.estimators.stream import latency_us
from walkbench.estimators.windows import WindowSet, WindowView, valid_ends

from . import online
from .records import OnlineMode, OnlineResult
from .timing import one_thread

#: Updates timed after the warm-up.
TIMED_UPDATES = 300
#: Untimed updates first (at least the window, so an exact streamer's buffer is full).
MIN_WARMUP = 50
#: Windows a ``predict`` call at a time for the dense exact estimates.
CHUNK = 4096


def update_latency(estimator, mode: str, test: WindowSet) -> dict[str, float | None]:
    """``p50``/``p99`` µs of one update in ``mode``, timed on ``TIMED_UPDATES`` samples of the split's
    start (the first test walk, and the next where it is shorter) after the warm-up."""
    warmup = max(MIN_WARMUP, test.window)
    samples = test.features[: warmup + TIMED_UPDATES]
    warmup = min(warmup, len(samples) // 2)
    with one_thread(estimator):
        times = latency_us(estimator.stream(mode), samples, warmup=warmup)
    return online.latency_summary(times)


def dense_estimates(estimator, mode: str, test: WindowSet) -> tuple[np.ndarray, np.ndarray | None]:
    """One estimate a sample of the split, ``(N, n_targets)`` normalised, and its predictive sigma
    (``None`` where the mode gives none); NaN where there is no estimate (``exact`` before a walk's
    first full window)."""

    out = np.full((len(test.features), test.n_targets), np.nan)
    std: np.ndarray | None = np.full_like(out, np.nan)
    if mode == "exact":
        ends = valid_ends(test.walk_starts, test.window)
        view = WindowView(test.features, ends, test.window)
        for start in range(0, len(ends), CHUNK):
            chunk = slice(start, start + CHUNK)
            out[ends[chunk]], part = predict_with_sigma(estimator, view[chunk])
            if part is None:
                std = None
            elif std is not None:
                std[ends[chunk]] = part
        return out, std
    streamer = estimator.stream(mode)
    for start, stop in zip(test.walk_starts[:-1], test.walk_starts[1:]):
        streamer.reset()
        for k in range(start, stop):
            estimate = streamer.update(test.features[k])
            out[k] = estimate.mean
            if estimate.sigma is None:
                std = None
            elif std is not None:
                std[k] = estimate.sigma
    return out, std


def label_segment(test: WindowSet, label_source: str) -> np.ndarray:
    """The segment index of each sample's label ``(N,)``: the hip's (meta ``segment``), or for the
    ``stance`` label the stance foot's, from where its labels change."""
    if label_source == "stance":
        return online.label_segments(test.targets)
    return test.meta["segment"]


def mode_metrics(
    estimate: np.ndarray, test: WindowSet, label_source: str = "hip", std: np.ndarray | None = None
) -> tuple[dict, dict, dict, dict]:
    """Per target from dense estimates ``(N, n_targets)`` and their sigmas (``None``: none):
    detection delays, sigma, sigma by time since the last boundary of the label's segment (with its
    ``edges_s``) and the 95 % interval's coverage."""
    t, segment, starts = test.meta["t"], label_segment(test, label_source), test.walk_starts
    since = online.time_since_boundary(t, segment, starts)
    delays, sigma, coverage = {}, {}, {}
    by_time: dict[str, list] = {"edges_s": online.SINCE_BOUNDARY_EDGES_S.tolist()}
    for k, name in enumerate(test.target_names):
        label = test.targets[:, k].astype(np.float64)
        delays[name] = online.detection_delays(t, estimate[:, k], label, segment, starts).to_document()
        error = estimate[:, k] - label
        sigma[name] = online.finite_std(error)
        by_time[name] = online.std_by_time_since_boundary(error, since).tolist()
        coverage[name] = None if std is None else online.coverage_95(error, std[:, k])
    return delays, sigma, by_time, coverage


def measure(estimator, test: WindowSet, label_source: str = "hip") -> OnlineResult:
    """Every mode of ``estimator.stream_modes`` on the test split (all its walks, every sample);
    ``label_source``: where the split's targets come from (``hip`` or ``stance``)."""
    modes = tuple(dict.fromkeys(estimator.stream_modes))
    by_mode = {}
    for mode in modes:
        latency = update_latency(estimator, mode, test)
        estimate, std = dense_estimates(estimator, mode, test)
        delays, sigma, by_time, coverage = mode_metrics(estimate, test, label_source, std)
        by_mode[mode] = OnlineMode(latency, delays, sigma, by_time, coverage)
    return OnlineResult(modes, by_mode, online.BUDGET_US)
