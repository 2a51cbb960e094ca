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

from walkbench.estimators.augment import sensor_group

#: How many training σ from its training mean a feature may read before it counts as out of range.
Z_LIMIT = 8.0
#: The fewest samples in a row that raise a flag, whatever the window: a swing's 0 N lasts about 12
#: samples, a stance's sole load never repeats; 1 s at 30 Hz is well beyond either.
MIN_SAMPLES = 30


#: The sensor group of a feature name: each foot's forces, each body's state (the augmentation's groups).
group_of = sensor_group


class SensorHealth:
    """Flags the groups of z-scored samples (``update``) whose features have read the same values, or
    some feature beyond ``Z_LIMIT``, at ``max(window, MIN_SAMPLES)`` samples in a row: a sensor dead
    from sample k on is flagged at sample k + that - 1."""

    def __init__(self, features: Sequence[str], window: int, z_limit: float = Z_LIMIT):
        names = [group_of(str(n)) for n in features]
        self.groups = list(dict.fromkeys(names))
        self._group = np.array([self.groups.index(g) for g in names], dtype=np.int64)  # each feature's
        self._sizes = np.bincount(self._group, minlength=len(self.groups))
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
        # Per group at once (a sample costs a few array calls, not a loop over the groups).
        all_same = np.bincount(self._group, weights=same, minlength=len(self.groups)) == self._sizes
        any_far = np.bincount(self._group, weights=far, minlength=len(self.groups)) > 0
        self._constant = np.where(all_same, self._constant + 1, 1)
        self._outside = np.where(any_far, self._outside + 1, 0)
        flagged = (self._constant >= self.samples) | (self._outside >= self.samples)
        if not flagged.any():
            return ()
        return tuple(g for g, f in zip(self.groups, flagged) if f)
