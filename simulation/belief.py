"""Terrain beliefs for the terrain-aware SIMBICON: where they come from and what they do to the gait.

A ``BeliefSource`` is asked once a sample: ``update(sample)`` answers ``(slope_deg, kp)`` (either
may be NaN: not known) or None (nothing new). ``simulate`` hands the answer to ``Adaptation``, which
keeps the belief in force and writes the target offsets it implies where the compiled step reads
them, so the belief that sample k produces acts on the physics steps after sample k, never on the
steps that led to it.

- ``Oracle``: the simulator's truth, the segment under the hip (the thesis's label) or under the
  stance foot.
- ``Delayed``: any source, its answers held back a number of samples (simulated lag).
- ``blind`` is no source at all: the offsets stay 0.0 and the walk is the blind walker's.

An estimator's source lives with the harness, which wraps a streamer; this package imports none.
A dataset walked by such a source gets it as a ``Gait``: a picklable description that each worker
opens once a walk.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .config import AdaptationConfig
from .controller import (
    N_OFFSETS,
    OFFSET_STANCE_ANKLE,
    OFFSET_STANCE_KNEE,
    OFFSET_SWING_ANKLE,
    OFFSET_SWING_HIP,
    OFFSET_TORSO,
)

#: Where the oracle reads the truth: the segment under the hip or under the stance foot.
ORACLE_SEGMENTS = ("hip", "stance")

#: A source's answer: (slope in degrees, stiffness kp in N/m), either NaN where not known.
Answer = tuple[float, float]


class BeliefSource(Protocol):
    """What ``simulate(..., belief=...)`` asks once a sample (see the module's docstring)."""

    def reset(self) -> None:
        """Forget the walk so far (called when a walk starts)."""

    def update(self, sample) -> Answer | None:
        """The belief from ``sample`` (a ``walking.Sample``) and the samples before it, or None."""


class Gait(Protocol):
    """A gait this package cannot make itself (an estimator's belief, made by the harness) that a
    dataset's walks are walked by: it travels to the worker that walks, so it pickles."""

    def identity(self) -> dict[str, Any]:
        """What walks, as JSON: recorded in the dataset's manifest and part of its cache key."""

    def open(self, sim) -> tuple[Callable[[Any], object] | None, BeliefSource]:
        """For one walk on ``sim`` (a ``SimConfig``): the ``on_sample`` listener that feeds the
        source (or None) and the source itself, both fresh."""


@dataclass
class Oracle:
    """The truth of the segment under the hip (``where="hip"``) or the stance foot (``"stance"``)."""

    where: str = "hip"

    def __post_init__(self) -> None:
        if self.where not in ORACLE_SEGMENTS:
            raise ValueError(f"unknown oracle segment {self.where!r}; known: {', '.join(ORACLE_SEGMENTS)}")

    def reset(self) -> None:
        pass

    def update(self, sample) -> Answer:
        if self.where == "hip":
            return (float(sample.slope), float(sample.kp))
        return (float(sample.slope_stance), float(sample.kp_stance))


def gait_belief(controller: str) -> BeliefSource | None:
    """The source a dataset's walks are walked with (``DatasetConfig.controller``): None for
    ``blind``, the hip oracle for ``oracle``."""
    if controller == "blind":
        return None
    if controller == "oracle":
        return Oracle()
    raise ValueError(f"a dataset is walked blind or by the oracle, not {controller!r}")


class Delayed:
    """``source``'s answers ``lag`` samples late: the answer to sample k is given at sample k + lag
    (None until then). ``lag`` 0 is ``source`` itself."""

    def __init__(self, source: BeliefSource, lag: int):
        if lag < 0:
            raise ValueError(f"lag must be at least 0 samples, got {lag}")
        self.source, self.lag = source, int(lag)
        self._queue: deque[Answer | None] = deque()

    @classmethod
    def by_seconds(cls, source: BeliefSource, delay_s: float, rate_hz: float) -> Delayed:
        """A lag of ``delay_s`` seconds, rounded to whole samples at ``rate_hz``."""
        return cls(source, int(round(delay_s * rate_hz)))

    def reset(self) -> None:
        self.source.reset()
        self._queue.clear()

    def update(self, sample) -> Answer | None:
        self._queue.append(self.source.update(sample))
        return self._queue.popleft() if len(self._queue) > self.lag else None


class Adaptation:
    """The belief in force and the target offsets it implies (``AdaptationConfig``'s law).

    ``take(answer, offsets)`` updates the belief from a source's answer, keeping each part that is
    None or not finite as it was (no belief at the start: that part's terms are 0), clips it to the
    law's range (counted in ``clips``, once a sample that needed it) and writes the offsets into
    ``offsets`` (``N_OFFSETS``,), the work array's view the compiled step reads.
    """

    def __init__(self, config: AdaptationConfig):
        self.config = config
        self.slope = math.nan  # deg, the belief in force (NaN: none yet)
        self.kp = math.nan  # N/m
        self.clips = 0

    def take(self, answer: Answer | None, offsets: np.ndarray) -> None:
        if answer is None:
            return
        c = self.config
        slope, kp = (float(v) for v in answer)
        clipped = False
        if math.isfinite(slope):
            self.slope = min(max(slope, -c.slope_limit), c.slope_limit)
            clipped = self.slope != slope
        if math.isfinite(kp):
            self.kp = min(max(kp, c.kp_range[0]), c.kp_range[1])
            clipped = clipped or self.kp != kp
        self.clips += clipped
        self.write(offsets)

    def write(self, offsets: np.ndarray) -> None:
        """The offsets of the belief in force, into ``offsets`` (0.0 for a part not believed)."""
        c = self.config
        assert offsets.shape == (N_OFFSETS,)
        angle = math.radians(self.slope) if math.isfinite(self.slope) else 0.0
        softness = max(0.0, (c.soft_kp - self.kp) / c.soft_kp) if math.isfinite(self.kp) else 0.0
        offsets[OFFSET_TORSO] = c.torso * angle
        offsets[OFFSET_SWING_HIP] = c.swing_hip * angle
        offsets[OFFSET_SWING_ANKLE] = c.swing_ankle * angle
        offsets[OFFSET_STANCE_ANKLE] = c.stance_ankle * angle
        offsets[OFFSET_STANCE_KNEE] = c.stance_knee_soft * softness

    @property
    def belief(self) -> Answer:
        return (self.slope, self.kp)
