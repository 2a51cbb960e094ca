"""The closed loop's walks and metrics: a row a walk, paired over controllers, and the interval."""

import math

import numpy as np
import pytest

from walkbench.harness import loop_metrics
from walkbench.harness.closed_loop import COLUMNS, Ground, LoopPlan, Walker, walk_ground
from walkbench.simulation.errors import ConfigError


def test_the_wilson_interval_matches_its_formula_and_stays_inside_0_1():
    assert loop_metrics.wilson(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-5)
    assert loop_metrics.wilson(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    assert loop_metrics.wilson(10, 10) == pytest.approx((0.72247, 1.0), abs=1e-5)
    lo, hi = loop_metrics.wilson(3, 50)
    assert lo < 3 / 50 < hi
    assert all(math.isnan(v) for v in loop_metrics.wilson(0, 0))


def test_a_walk_stalls_when_its_hip_advances_too_little_over_ten_seconds():
    t = np.arange(0, 60, 1 / 30)
    assert not loop_metrics.stalled(t, 1.0 * t, fell=False)
    pause = np.where(t < 20, t, np.where(t < 32, 20.0, t - 12.0))  # 12 s standing still
    assert loop_metrics.stalled(t, pause, fell=False)
    assert not loop_metrics.stalled(t, pause, fell=True)  # a fall is a fall, not a stall
    slow = 0.25 * t
    assert loop_metrics.stalled(t, slow, fell=False) and not loop_metrics.stalled(t, 0.35 * t, fell=False)
    short = t[t < 5]
    assert loop_metrics.stalled(short, 0.1 * short, fell=False) and not loop_metrics.stalled(short, short, fell=False)


def test_falls_per_km():
    assert loop_metrics.falls_per_km(3, 1500.0) == pytest.approx(2.0)
    assert math.isnan(loop_metrics.falls_per_km(0, 0.0))


def test_blind_and_oracle_walk_the_same_ground_and_the_oracle_keeps_its_feet():
    """Walk 0 of seed 41 on ±15° ground: the blind walker falls near 4 s, the oracle-adapted one walks."""
    ground, plan = Ground("steep", 15.0), LoopPlan(walks=1, seconds=8.0, seed=41)
    blind = walk_ground(ground, Walker("blind"), plan)
    oracle = walk_ground(ground, Walker("oracle"), plan)
    assert list(blind[0]) == COLUMNS and list(oracle[0]) == COLUMNS
    assert (blind[0]["walk"], blind[0]["seed"]) == (oracle[0]["walk"], oracle[0]["seed"]) == (0, 41)
    assert blind[0]["fell"] and 3.0 < blind[0]["fall_time"] < 5.0 and math.isnan(blind[0]["belief_sigma_slope"])
    assert not oracle[0]["fell"] and math.isnan(oracle[0]["fall_time"])
    assert oracle[0]["belief_sigma_slope"] == 0.0 and oracle[0]["belief_sigma_kp"] == 0.0  # the truth itself
    assert oracle[0]["speed_mps"] == pytest.approx(oracle[0]["distance_m"] / 8.0)
    assert not oracle[0]["stalled"] and oracle[0]["estimator"] == oracle[0]["training"] == ""
    assert math.isnan(oracle[0]["update_p50_us"])  # no estimator, no update to time


def test_a_lagging_oracle_believes_the_truth_of_samples_ago():
    ground = Ground("steep", 15.0)
    late = walk_ground(ground, Walker("oracle"), LoopPlan(walks=1, seconds=8.0, seed=41, delay=1.0))
    assert late[0]["belief_sigma_slope"] > 0.0  # a second late, the belief misses the boundaries


@pytest.mark.parametrize(
    "walker, needle",
    [
        (Walker("smart"), "unknown controller 'smart'"),
        (Walker("estimated"), "--controller estimated needs a run folder"),
        (Walker("oracle", run_folder="somewhere"), "controller oracle walks without a run"),
    ],
)
def test_a_walker_that_cannot_walk_is_refused_before_any_walk(walker, needle):
    with pytest.raises(ConfigError, match=needle):
        walk_ground(Ground("g", 5.0), walker, LoopPlan(walks=1, seconds=1.0))
