"""The closed loop's metrics: pure functions of walks' outcomes.

- ``wilson``: the 95 % Wilson score interval of a fall rate (k falls in n walks), which stays inside
  [0, 1] and is not degenerate at 0 or n falls, where the normal approximation is.
- ``stalled``: whether a walk that did not fall came to (nearly) a standstill: its hip advanced
  less than ``STALL_SPEED`` m/s over some ``STALL_WINDOW`` s.
- ``falls_per_km``: falls per kilometre walked by all the walks together.
- ``walk_speed``: a walk's mean forward speed, up to its fall where it fell.
"""

from __future__ import annotations

import math

import numpy as np

#: A walk stalls when over some window this long (s) its hip advances at less than this (m/s).
STALL_WINDOW = 10.0
STALL_SPEED = 0.3
Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``k / n`` (NaNs for ``n`` 0)."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def stalled(
    t: np.ndarray, hip_x: np.ndarray, fell: bool, window: float = STALL_WINDOW, speed: float = STALL_SPEED
) -> bool:
    """Whether a walk that did not fall advanced less than ``speed * window`` m over some ``window``
    s of its samples ``t`` ``(n,)`` s and ``hip_x`` ``(n,)`` m (a fall is counted as a fall, not a
    stall; a walk shorter than ``window`` is judged over its whole length)."""
    t, hip_x = np.asarray(t, np.float64), np.asarray(hip_x, np.float64)
    if fell or t.size < 2:
        return False
    if t[-1] - t[0] < window:
        return bool(hip_x[-1] - hip_x[0] < speed * (t[-1] - t[0]))
    end = np.searchsorted(t, t + window)  # the first sample at least ``window`` later
    ok = end < t.size
    advance = hip_x[end[ok]] - hip_x[np.flatnonzero(ok)]
    return bool((advance < speed * window).any())


def falls_per_km(falls: int, distance_m: float) -> float:
    """Falls per kilometre walked (NaN when nothing was walked)."""
    return falls / (distance_m / 1000.0) if distance_m > 0 else math.nan


def walk_speed(walk) -> float:
    """A ``walking.Walk``'s mean forward speed (m/s): its distance over the time it walked (up to
    its fall where it fell; 0 for a walk of no time)."""
    seconds = float(walk.fall_time if walk.fall_time is not None else walk.sim_seconds)
    return float(walk.distance / seconds) if seconds > 0 else 0.0
