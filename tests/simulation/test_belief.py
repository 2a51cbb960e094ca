"""The terrain-aware SIMBICON: its belief sources, its law, and when a belief reaches the controller."""

import math

import numpy as np
import pytest

from walkbench.simulation import walking
from walkbench.simulation.belief import Adaptation, Delayed, Oracle
from walkbench.simulation.config import AdaptationConfig, SimConfig, TerrainConfig
from walkbench.simulation.controller import N_OFFSETS, OFFSET_STANCE_KNEE, OFFSET_SWING_HIP, OFFSET_TORSO
from walkbench.simulation.terrain import walk_terrain

ZERO_GAINS = AdaptationConfig(torso=0.0, swing_hip=0.0, swing_ankle=0.0, stance_ankle=0.0, stance_knee_soft=0.0)


class Scripted:
    """A belief source that answers ``answers[k]`` at sample k (None past the script's end)."""

    def __init__(self, answers):
        self.answers, self.k, self.resets = list(answers), 0, 0

    def reset(self):
        self.k, self.resets = 0, self.resets + 1

    def update(self, sample):
        answer = self.answers[self.k] if self.k < len(self.answers) else None
        self.k += 1
        return answer


def test_zero_gains_under_a_belief_walk_as_the_blind_walker_bit_for_bit():
    terrain_config = TerrainConfig(slope_max=12.0)
    config = SimConfig(terrain=terrain_config, adaptation=ZERO_GAINS)
    terrain = walk_terrain(terrain_config, 6.0, 7, 0)
    blind = walking.simulate(config, terrain, 6.0)
    believing = walking.simulate(config, terrain, 6.0, belief=Oracle())
    assert blind.belief is None and believing.belief is not None
    assert not np.isnan(believing.belief).any()  # it did believe, from the first sample on
    for name in ("features", "labels", "stance_labels", "hip_x", "fsm_state", "label_seen"):
        assert getattr(blind, name).tobytes() == getattr(believing, name).tobytes(), name
    assert (blind.fell, blind.distance) == (believing.fell, believing.distance)


def test_a_belief_reaches_the_controller_from_the_step_after_its_sample(monkeypatch):
    """The source answers at sample 3 only; every physics step up to that sample's walks with no
    offset, and the very next step with the offsets the law gives that belief."""
    offsets_at = {}
    original = walking.physics_step

    def logged(positions, velocities, constants, ground, vertex_state, touching, work):
        offsets_at[int(work[walking.STEPS]) + 1] = work[walking.OFFSETS : walking.TOUCHED].copy()
        return original(positions, velocities, constants, ground, vertex_state, touching, work)

    monkeypatch.setattr(walking, "physics_step", logged)
    config = SimConfig()
    terrain = walk_terrain(config.terrain, 1.0, 3, 0)
    samples = []
    source = Scripted([None, None, None, (8.0, 600.0)])
    walking.simulate(config, terrain, 0.5, on_sample=samples.append, belief=source)
    assert source.resets == 1
    sample_step = int(round(samples[3].t / config.body.dt))
    expected = np.zeros(N_OFFSETS)
    law = Adaptation(config.adaptation)
    law.take((8.0, 600.0), expected)
    assert np.count_nonzero(expected) >= 4  # the default law moves the targets for this belief
    assert all(not offsets.any() for step, offsets in offsets_at.items() if step <= sample_step)
    assert np.array_equal(offsets_at[sample_step + 1], expected)
    assert np.array_equal(offsets_at[max(offsets_at)], expected)  # held: nothing new came after


def test_the_oracle_walks_where_the_blind_walker_falls():
    """Two 10-s walks on ±15° ground (seed 41, walks 0 and 5: the blind walker falls in both near
    4 s); with the simulator's truth under the hip the same walks are walked to the end."""
    terrain_config = TerrainConfig(slope_max=15.0)
    config = SimConfig(terrain=terrain_config)
    for index in (0, 5):
        terrain = walk_terrain(terrain_config, 10.0, 41, index)
        blind = walking.simulate(config, terrain, 10.0)
        adapted = walking.simulate(config, terrain, 10.0, belief=Oracle())
        assert blind.fell and not adapted.fell, index
        assert adapted.distance > 5.0 and adapted.clips == 0


def test_the_stance_oracle_reads_the_stance_foot_segment():
    sample = walking.Sample(0.0, np.zeros(45), 0.0, 0, 0.0, 1, 4.0, 2000.0, True, -3.0, 1500.0)
    assert Oracle().update(sample) == (4.0, 2000.0)
    assert Oracle("stance").update(sample) == (-3.0, 1500.0)
    with pytest.raises(ValueError, match="unknown oracle segment 'knee'"):
        Oracle("knee")


def test_a_delayed_source_answers_each_sample_lag_samples_late():
    source = Delayed(Scripted([(1.0, 1.0), None, (3.0, 3.0), (4.0, 4.0)]), lag=2)
    assert [source.update(None) for _ in range(6)] == [None, None, (1.0, 1.0), None, (3.0, 3.0), (4.0, 4.0)]
    source.reset()  # a new walk: the queue is emptied and the source reset with it
    assert source.source.resets == 1 and source.update(None) is None
    assert Delayed.by_seconds(Scripted([]), 0.3, 30.0).lag == 9
    with pytest.raises(ValueError, match="lag must be at least 0"):
        Delayed(Scripted([]), -1)


def test_a_non_finite_part_leaves_its_belief_and_a_belief_out_of_range_is_clipped_and_counted():
    config = AdaptationConfig(stance_knee_soft=0.2)
    law, offsets = Adaptation(config), np.full(N_OFFSETS, np.nan)
    law.take((math.nan, math.inf), offsets)  # an estimator whose window is not full yet
    assert math.isnan(law.slope) and math.isnan(law.kp) and not offsets.any()  # blind: all 0.0
    law.take((10.0, math.nan), offsets)
    assert (law.slope, math.isnan(law.kp)) == (10.0, True)
    assert offsets[OFFSET_TORSO] == pytest.approx(config.torso * math.radians(10.0))
    assert offsets[OFFSET_STANCE_KNEE] == 0.0  # no stiffness believed: no knee term
    law.take((math.nan, 500.0), offsets)  # the slope stays 10 degrees
    assert offsets[OFFSET_SWING_HIP] == pytest.approx(config.swing_hip * math.radians(10.0))
    assert offsets[OFFSET_STANCE_KNEE] == pytest.approx(0.2 * (1000.0 - 500.0) / 1000.0)
    assert law.clips == 0
    law.take((90.0, 1e9), offsets)
    assert law.belief == (config.slope_limit, config.kp_range[1]) and law.clips == 1
    law.take((-90.0, 1.0), offsets)
    assert law.belief == (-config.slope_limit, config.kp_range[0]) and law.clips == 2
    law.take(None, offsets)  # nothing new: nothing changes
    assert law.clips == 2 and law.belief == (-config.slope_limit, config.kp_range[0])
