"""``DatasetInfo``: the physical constants of the walks behind a window set, typed.

An estimator with a physical model (the EKF) needs facts about how the walks were made: the
sampling rate, the ground contact's damping, the walker's limb lengths and sole, and the terrain's
ranges. The harness reads them once from the dataset's manifest (falling back to the simulator's
own defaults for a manifest that predates a key) and hands them over as this frozen record on
``WindowSet.info``, so no estimator parses the manifest or keeps a copy of the simulator's defaults.
The estimators package imports nothing from the simulator: the record is plain numbers.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DatasetInfo:
    """How the walks were simulated: sampling, contact, body and terrain ranges (SI units, slope in degrees)."""

    rate_hz: float  # samples a simulated second
    kd_ratio: float  # s: the contact's damping, kd = kd_ratio * kp
    sole_vertices: int  # contact points along each sole, heel to toe
    torso_length: float  # m, hip to neck
    upper_leg_length: float  # m, hip to knee
    lower_leg_length: float  # m, knee to ankle
    foot_length: float  # m, heel to toe
    foot_height: float  # m, ankle to sole
    heel_behind_ankle: float  # m, how far the sole reaches behind the ankle
    segment_length: float  # m, horizontal length of one terrain segment (slope and kp constant on it)
    slope_max: float  # deg: a chunk's slope m ~ U[-slope_max, slope_max], then 0, then -m
    stiffness: tuple[float, float]  # N/m: the ground stiffness kp ~ U[lo, hi], afresh on every segment

    @property
    def dt(self) -> float:
        """Seconds between two samples."""
        return 1.0 / self.rate_hz
