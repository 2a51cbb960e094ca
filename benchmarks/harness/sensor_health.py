"""Whether a streamer's sensors still read like sensors: a flag a sensor group that reads constant, or
out of its training range, for longer than a window.

A dead force sensor reads 0 N at every sample; a foot in the air does too, but for one swing (about
12 samples at 30 Hz), never for a whole window of 30. A state sensor that sticks repeats its value.
Either way an estimate made from it is worth little, however narrow its σ: a controller should not
walk by it. The groups: each foot's forces and each body's state (distance, angle, angular
velocity; the torso's with its velocities), by the features' names.

The training range of a feature is taken as its training mean ± ``Z_LIMIT`` training σ: the run
records the mean and σ of each feature (its ``scaling``), not its extremes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: How many training σ from its training mean a feature may read before it counts as out of range.
Z_LIMIT = 8.0
#: The fewest samples in a row that raise a flag, whatever the window: a swing's 0 N lasts about 12
#: samples, a stance's sole load never repeats; 1 s at 30 Hz is well beyond either.
MIN_SAMPLES = 30


def group_of(name: str) -> str:
    """The sensor group of a feature name: ``r_foot forces``, ``l_upper_leg``, ``torso``, …"""
    if "_foot_force" in name:
        return f"{name.split('_foot_force')[0]}_foot forces"
    return "torso" if name.startswith("torso") else name.rsplit("_", 1)[0]


class SensorHealth:
    """Flags the groups of z-scored samples (``update``) whose features have read the same values, or
    some feature beyond ``Z_LIMIT``, at ``max(window, MIN_SAMPLES)`` samples in a row: a sensor dead
    from sample k on is flagged at sample k + that - 1."""

    def __init__(self, features: Sequence[str], window: int, z_limit: float = Z_LIMIT):
        names = [group_of(str(n)) for n in features]
        self.groups = list(dict.fromkeys(names))
        self.columns = [np.array([i for i, g in enumerate(names) if g == group]) for group in self.groups]
        self.samples = max(int(window), MIN_SAMPLES)
        self.z_limit = float(z_limit)
        self.reset()

    def reset(self) -> None:
        """A new walk: no history."""
        self._last: np.ndarray | None = None
        self._constant = np.zeros(len(self.groups), dtype=np.int64)  # samples in a row reading the same
        self._outside = np.zeros(len(self.groups), dtype=np.int64)  # samples in a row out of range

    def update(self, z: np.ndarray) -> tuple[str, ...]:
        """Take one z-scored sample (the model's features, in its order); the groups flagged now."""
        z = np.asarray(z, dtype=np.float64)
        same = np.zeros(len(z), dtype=bool) if self._last is None else z == self._last
        self._last = z.copy()
        far = ~(np.abs(z) <= self.z_limit)  # NaN counts as out of range
        for k, columns in enumerate(self.columns):
            self._constant[k] = self._constant[k] + 1 if same[columns].all() else 1
            self._outside[k] = self._outside[k] + 1 if far[columns].any() else 0
        flagged = (self._constant >= self.samples) | (self._outside >= self.samples)
        return tuple(g for g, f in zip(self.groups, flagged) if f)
