"""Typed configuration of the walker, its controller, the ground and the dataset.

Every number that shapes the simulation lives here, with the thesis table it comes from. Where the
walking controller departs from Table 4.3 the field says so and why (see ``GaitConfig``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class BodyConfig:
    """The planar 7-body biped of Table 4.1 (masses in kg, lengths in m)."""

    torso_mass: float = 70.0  # kg, Table 4.1
    torso_length: float = 0.48  # m
    upper_leg_mass: float = 5.0  # kg (URL, ULL)
    upper_leg_length: float = 0.45  # m
    lower_leg_mass: float = 4.0  # kg (LRL, LLL)
    lower_leg_length: float = 0.45  # m
    foot_mass: float = 1.0  # kg (RF, LF)
    foot_length: float = 0.25  # m
    foot_height: float = 0.05  # m, ankle to sole; not in the thesis
    heel_behind_ankle: float = 0.06  # m, sole extends this far behind the ankle; not in the thesis
    torso_depth: float = 0.20  # m, box thickness for the inertia only
    limb_depth: float = 0.08  # m, box thickness for the leg inertias only
    n_sole_vertices: int = 22  # contact points per sole, section 4.1.1
    torque_limit: float = 300.0  # N*m per joint, section 4.1.1
    dt: float = 0.0005  # s, physics time step, section 4.1
    gravity: float = 9.81  # m/s^2


@dataclass(frozen=True)
class GainsConfig:
    """Joint PD gains of Table 4.2: kp in N*m/rad, kd in N*m*s/rad."""

    torso_kp: float = 4200.0  # virtual torso PD, realised through the stance hip
    torso_kd: float = 420.0
    hip_kp: float = 800.0  # URL, ULL
    hip_kd: float = 80.0
    knee_kp: float = 700.0  # LRL, LLL
    knee_kd: float = 70.0
    ankle_kp: float = 80.0  # RF, LF
    ankle_kd: float = 8.0


@dataclass(frozen=True)
class GaitConfig:
    """SIMBICON finite-state-machine targets (section 3.1, Table 4.3); angles in degrees.

    Values that differ from Table 4.3, and why: with the table as given the walker falls within a few
    seconds on soft ground (kp near 1000 N/m) and on the random terrain (a prototype saw 20 falls in
    20 walks). The set below is the one that prototype measured to walk; the fields marked *differs*
    are the changes.
    """

    state_duration: float = 0.301  # s, states 1 and 3 (Table 4.3: 0.31) -- differs slightly
    contact_force: float = 20.0  # N, swing-foot normal force that ends states 2 and 4 (debounce)
    max_contact_wait: float = 1.0  # s, states 2 and 4 give up waiting for contact after this
    cd: float = 0.521  # rad/m, swing-hip feedback on d (Table 4.3: 10) -- differs
    cv: float = 0.158  # rad/(m/s), swing-hip feedback on v (Table 4.3: 4) -- differs
    torso: float = 5.35  # deg forward, world frame (Table 4.3: 1.5) -- differs
    swing_hip: tuple[float, float] = (34.9, -1.54)  # deg, world frame (Table: 46, -7) -- differs
    swing_knee: tuple[float, float] = (74.6, 16.9)  # deg flexion (Table: 68, 17) -- differs
    swing_ankle: tuple[float, float] = (-9.0, -5.0)  # deg, negative = toe up (Table 4.3)
    stance_knee: tuple[float, float] = (8.0, 15.7)  # deg flexion (Table 4.3)
    stance_ankle: tuple[float, float] = (-7.0, -3.0)  # deg, negative = toe up (Table 4.3)
    start_speed: float = 0.5  # m/s forward at t = 0

    def rad(self, name: str) -> tuple[float, float]:
        """The (states 1/3, states 2/4) pair of a target, converted to radians in this one place."""
        pair = getattr(self, name)
        if not isinstance(pair, tuple):
            pair = (pair, pair)
        return (math.radians(pair[0]), math.radians(pair[1]))


@dataclass(frozen=True)
class ContactConfig:
    """The spring-damper ground contact of section 3.2."""

    kd_ratio: float = 0.1  # kd = kd_ratio * kp, section 4.1.1
    mu: float = 0.9  # friction coefficient; the thesis gives none


@dataclass(frozen=True)
class TerrainConfig:
    """Repeated 3-segment chunks of section 4.1.2: slope m1, then 0, then -m1."""

    segment_length: float = 4.0  # m, horizontal length of a segment
    slope_max: float = 5.0  # deg, m1 ~ U[-slope_max, slope_max]
    stiffness: tuple[float, float] = (1000.0, 3000.0)  # N/m, kp ~ U[lo, hi] per segment


@dataclass(frozen=True)
class SensorConfig:
    """Sampling of section 4.3.1."""

    rate_hz: float = 30.0  # samples per simulated second
    force_block: int = 4  # consecutive force components averaged into one feature


@dataclass(frozen=True)
class FallConfig:
    """When a walk counts as fallen, and how much of it is then dropped."""

    min_hip_height: float = 0.55  # m above the ground under the hip
    max_torso_tilt: float = 60.0  # deg from upright
    drop_seconds: float = 1.0  # s of samples discarded before a fall


@dataclass(frozen=True)
class AdaptationConfig:
    """The terrain-aware SIMBICON: offsets added to the gait's targets from a terrain belief.

    SIMBICON (Yin et al. 2007) changes a gait by changing its state targets; here the targets
    follow a law of the believed terrain (the thesis's motivation: estimates that enhance control,
    chapter 1): per radian of believed slope the torso leans forward and the swing hip reaches further forward (uphill:
    positive), both ankles turn toe up (negative, the gait's sign); on ground believed softer than
    ``soft_kp`` the stance knee bends by ``stance_knee_soft`` (rad) times the softness
    ``(soft_kp - kp) / soft_kp`` (0 on ground at least as stiff). Every offset applies to both
    states of a pair. A belief outside ``slope_limit`` or ``kp_range`` is clipped to it (and the
    clip counted). The gains were chosen by measurement on seeds no test or suite uses; zero gains,
    or no belief at all (the ``blind`` source), give the blind controller bit for bit.
    """

    torso: float = 0.75  # rad of forward lean per rad of slope
    swing_hip: float = 0.5  # rad of swing-hip target (forward) per rad of slope
    swing_ankle: float = -1.0  # rad per rad of slope (negative: toe up uphill)
    stance_ankle: float = -1.0  # rad per rad of slope
    stance_knee_soft: float = 0.3  # rad of stance-knee flexion at softness 1 (kp -> 0)
    soft_kp: float = 1000.0  # N/m: ground below this stiffness counts as soft
    slope_limit: float = 25.0  # deg: the law's range of slope beliefs, either way
    kp_range: tuple[float, float] = (100.0, 10000.0)  # N/m: the law's range of stiffness beliefs


@dataclass(frozen=True)
class SimConfig:
    """Everything that shapes one walk."""

    body: BodyConfig = field(default_factory=BodyConfig)
    gains: GainsConfig = field(default_factory=GainsConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    falls: FallConfig = field(default_factory=FallConfig)
    adaptation: AdaptationConfig = field(default_factory=AdaptationConfig)  # used only under a belief


@dataclass(frozen=True)
class DatasetConfig:
    """One dataset: how many walks, how long, which seed, how they split."""

    episodes: int = 380  # total walks, split by ``split_fractions``
    seconds: float = 60.0  # simulated seconds a walk
    seed: int = 0
    split_fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)  # train, val, test
    sim: SimConfig = field(default_factory=SimConfig)
    controller: str = "blind"  # the gait that walks it: blind, or adapted to the truth (oracle)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


#: Named dataset sizes. ``quick`` finishes in well under a minute on one core; ``paper`` holds
#: 304 train walks of 60 s (5.07 h) and 38 walks (38 min) each for validation and test.
PROFILES: dict[str, dict] = {
    "quick": {"episodes": 10, "seconds": 15.0},
    "paper": {"episodes": 380, "seconds": 60.0},
}


def from_dict(cls, data: dict):
    """Rebuild a (nested) config dataclass from ``dataclasses.asdict`` output."""
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        value = data[f.name]
        if dataclasses.is_dataclass(f.default_factory if f.default_factory is not dataclasses.MISSING else None):
            value = from_dict(f.default_factory, value)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[f.name] = value
    return cls(**kwargs)
