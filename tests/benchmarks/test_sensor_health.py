"""The sensor-health flag: a dead or stuck group is flagged within a window, a walking foot is not,
and a flagged stream's belief is the blind walker's."""

import numpy as np

from walkbench.harness.beliefs import BLIND_BELIEF
from walkbench.harness.sensor_health import MIN_SAMPLES, SensorHealth, group_of
from walkbench.harness.walk import EstimateRecorder
from walkbench.simulation.belief import Adaptation
from walkbench.simulation.config import AdaptationConfig
from walkbench.simulation.controller import N_OFFSETS

NAMES = ["torso_vx", "torso_angle", "r_foot_angle", "r_foot_force0", "r_foot_force1", "l_foot_force0"]


def test_groups_are_each_foot_s_forces_and_each_body_s_state():
    groups = ["torso", "torso", "r_foot", "r_foot forces", "r_foot forces", "l_foot forces"]
    assert [group_of(n) for n in NAMES] == groups


def test_a_group_that_reads_constant_for_a_window_is_flagged_and_a_swing_is_not():
    health = SensorHealth(NAMES, window=30)
    rng = np.random.default_rng(0)
    flags = []
    for k in range(120):
        z = rng.normal(size=len(NAMES))
        z[5] = -1.3 if (k // 12) % 2 else z[5]  # the left foot in the air 12 samples of 24: 0 N, constant
        if k >= 40:
            z[3:5] = -1.1  # the right foot's sensor dies at sample 40
        flags.append(health.update(z))
    first = next(k for k, f in enumerate(flags) if f)
    assert first == 40 + 30 - 1  # within a window of the death, and not before: the swings never
    assert all(f == ("r_foot forces",) for f in flags[first:])
    health.reset()
    assert health.update(np.zeros(len(NAMES))) == ()


def test_a_feature_out_of_its_training_range_for_a_window_is_flagged():
    health = SensorHealth(NAMES, window=5)  # a short window: the flag still waits MIN_SAMPLES
    rng = np.random.default_rng(1)
    seen = [health.update(np.r_[rng.normal(size=5), 50.0 + k]) for k in range(MIN_SAMPLES + 1)]
    assert seen[MIN_SAMPLES - 2] == () and seen[MIN_SAMPLES - 1] == ("l_foot forces",)
    assert health.update(np.r_[rng.normal(size=5), np.nan]) == ("l_foot forces",)


class _Sample:
    t, hip_x, slope, compliance, features = 0.0, 0.0, 5.0, 800.0, np.zeros(6)


class _Streamer:
    def __init__(self, flags):
        self.flags = flags

    def update(self, raw):
        from walkbench.harness.online_model import OnlineEstimate

        return OnlineEstimate(np.array([4.0, 700.0]), None, ("slope", "compliance"), ("deg", "N/m"), self.flags)


def test_a_flagged_stream_s_belief_gives_the_blind_walker_s_offsets():
    healthy = EstimateRecorder(_Streamer(()), {}, ("slope", "compliance"))
    healthy(_Sample())
    assert healthy.answer() == (4.0, 700.0)
    dead = EstimateRecorder(_Streamer(("r_foot forces",)), {}, ("slope", "compliance"))
    dead(_Sample())
    assert dead.answer() == BLIND_BELIEF and dead.flagged_samples == 1
    assert dead.rows["sensor_flags"] == ["r_foot forces"]
    law, offsets = Adaptation(AdaptationConfig()), np.full(N_OFFSETS, 9.0)
    law.take(BLIND_BELIEF, offsets)
    assert np.array_equal(offsets, np.zeros(N_OFFSETS)) and law.clips == 0
