"""The piecewise-linear ground of section 4.1.2: repeated chunks of slopes (m1, 0, -m1)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .config import TerrainConfig


@dataclass(frozen=True)
class Terrain:
    """A continuous ground line z = h(x) made of equal-length segments.

    Segment ``i`` spans ``[x0[i], x0[i] + length)`` horizontally, starts at height ``h0[i]``, rises at
    ``slope[i]`` (rad) and has stiffness ``kp[i]`` (N/m). Arrays have shape ``(n_segments,)``.
    """

    x0: np.ndarray
    h0: np.ndarray
    slope: np.ndarray
    kp: np.ndarray
    length: float

    @classmethod
    def generate(cls, config: TerrainConfig, distance: float, rng: np.random.Generator) -> Terrain:
        """Draw enough chunks to cover ``distance`` metres ahead of x = 0.

        The walk starts at x = 0 in the middle of the first chunk's flat segment, so the first
        segment (slope m1) lies behind the walker and the pattern is intact everywhere.
        """
        length = config.segment_length
        start = -1.5 * length
        n_chunks = max(1, math.ceil((distance - start) / (3 * length)) + 1)
        slopes = []
        for _ in range(n_chunks):
            m1 = rng.uniform(-config.slope_max, config.slope_max)
            slopes.extend([m1, 0.0, -m1])
        slope = np.radians(np.asarray(slopes, dtype=np.float64))
        kp = rng.uniform(config.stiffness[0], config.stiffness[1], size=slope.size)
        return cls.from_segments(slope, kp, length, start)

    @classmethod
    def from_segments(cls, slope_rad, kp, length: float, start: float) -> Terrain:
        """Build a continuous terrain from per-segment slopes (rad) and stiffnesses (N/m)."""
        slope = np.asarray(slope_rad, dtype=np.float64)
        kp = np.asarray(kp, dtype=np.float64)
        x0 = start + length * np.arange(slope.size, dtype=np.float64)
        rise = length * per_segment(math.tan, slope)
        h0 = np.concatenate([[0.0], np.cumsum(rise)[:-1]])
        # Put the ground under the start (x = 0) at height 0.
        index0 = int((0.0 - start) // length)
        h0 = h0 - (h0[index0] + (0.0 - x0[index0]) * math.tan(slope[index0]))
        return cls(x0=x0, h0=h0, slope=slope, kp=kp, length=float(length))

    @classmethod
    def flat(cls, kp: float = 2000.0, length: float = 4.0, n_segments: int = 60) -> Terrain:
        """Level ground of one stiffness, for tests and demonstrations."""
        return cls.from_segments(np.zeros(n_segments), np.full(n_segments, kp), length, -2 * length)

    @functools.cached_property
    def cos_slope(self) -> np.ndarray:
        """cos of each segment's slope, (n_segments,); see ``per_segment``."""
        return per_segment(math.cos, self.slope)

    @functools.cached_property
    def sin_slope(self) -> np.ndarray:
        """sin of each segment's slope, (n_segments,)."""
        return per_segment(math.sin, self.slope)

    @functools.cached_property
    def tan_slope(self) -> np.ndarray:
        """tan of each segment's slope, (n_segments,)."""
        return per_segment(math.tan, self.slope)

    @property
    def start(self) -> float:
        return float(self.x0[0])

    @property
    def end(self) -> float:
        return float(self.x0[-1] + self.length)

    def segment(self, x):
        """Index of the segment under horizontal position(s) ``x`` (clipped to the ends)."""
        index = np.floor((np.asarray(x, dtype=np.float64) - self.x0[0]) / self.length).astype(np.int64)
        return np.clip(index, 0, self.x0.size - 1)

    def height(self, x):
        """Ground height h(x) in m."""
        i = self.segment(x)
        return self.h0[i] + (np.asarray(x) - self.x0[i]) * self.tan_slope[i]

    def locate(self, x: float) -> tuple[int, float, float]:
        """``segment``, ``height`` and ``boundary_distance`` at one position, as those give them.

        The same operations in the same order on Python floats, which for one value cost a tenth
        of numpy's (the walk samples 30 times a simulated second). A position that is not finite
        goes the numpy way, whose clipping gives it a segment.
        """
        if not math.isfinite(x):
            return int(self.segment(x)), float(self.height(x)), float(self.boundary_distance(x))
        x0, h0, tan = self._rows
        length = self.length
        offset = (x - x0[0]) / length
        i = min(max(math.floor(offset), 0), len(x0) - 1)
        return i, h0[i] + (x - x0[i]) * tan[i], (offset - round(offset)) * length

    @functools.cached_property
    def _rows(self) -> tuple[list[float], list[float], list[float]]:
        return self.x0.tolist(), self.h0.tolist(), self.tan_slope.tolist()

    def boundary_distance(self, x):
        """Signed distance (m) from ``x`` to the nearest segment boundary, negative before it."""
        offset = (np.asarray(x, dtype=np.float64) - self.x0[0]) / self.length
        nearest = np.round(offset)
        return (offset - nearest) * self.length


def per_segment(function, values: np.ndarray) -> np.ndarray:
    """``function`` (from ``math``) of each value, (n,) float64.

    Not numpy's ufuncs: numpy picks SIMD kernels for the processor it runs on, and its AVX-512 tan
    differs from its AVX2 (and scalar) tan in the last bit for some slopes. A walk is chaotic, so
    one bit of ground height grows into a different walk within a minute. ``math`` calls the C
    library, the same scalar functions the compiled physics kernels call, on every x86-64 CPU.
    """
    return np.array([function(v) for v in np.asarray(values, dtype=np.float64).tolist()], dtype=np.float64)


def walk_terrain(config: TerrainConfig, seconds: float, seed: int, index: int) -> Terrain:
    """The ground of walk ``episode`` of a dataset of ``seconds``-long walks and seed ``seed``.

    Drawn from the generator seeded ``[seed, index]``, long enough for a fast walker (3 m/s for
    the whole walk, plus a margin). Generation and ``bench data show``'s replay both build a walk's
    ground here: the replay reproduces the stored walk only because they share this recipe.
    """
    return Terrain.generate(config, 3.0 * seconds + 20.0, np.random.default_rng([seed, index]))
