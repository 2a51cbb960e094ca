"""Terrain: the chunk pattern, the ranges and continuity (section 4.1.2)."""

import numpy as np
import pytest

from walkbench.simulation.config import TerrainConfig
from walkbench.simulation.terrain import Terrain


@pytest.fixture
def terrain():
    return Terrain.generate(TerrainConfig(), 300.0, np.random.default_rng(5))


def test_segments_follow_m1_zero_minus_m1(terrain):
    slopes = np.degrees(terrain.slope)
    assert slopes.size % 3 == 0
    chunks = slopes.reshape(-1, 3)
    assert np.allclose(chunks[:, 1], 0.0)
    assert np.allclose(chunks[:, 2], -chunks[:, 0])
    assert np.allclose(np.diff(terrain.x0), 4.0)


def test_slopes_and_stiffness_stay_in_their_ranges(terrain):
    slopes = np.degrees(terrain.slope)
    assert np.all(np.abs(slopes) <= 5.0)
    assert np.abs(slopes[::3]).max() > 3.0  # the range is used, not just its middle
    assert np.all((terrain.kp >= 1000.0) & (terrain.kp <= 3000.0))
    assert terrain.kp.max() - terrain.kp.min() > 1000.0


def test_ranges_are_configurable():
    config = TerrainConfig(slope_max=8.0, stiffness=(500.0, 600.0))
    terrain = Terrain.generate(config, 300.0, np.random.default_rng(0))
    assert np.abs(np.degrees(terrain.slope)).max() > 5.0
    assert terrain.kp.min() >= 500.0 and terrain.kp.max() <= 600.0


def test_surface_is_continuous_and_starts_level_at_zero(terrain):
    eps = 1e-9
    for x in terrain.x0[1:]:
        assert terrain.height(x - eps) == pytest.approx(terrain.height(x + eps), abs=1e-6)
    assert terrain.height(0.0) == pytest.approx(0.0)
    assert terrain.slope[terrain.segment(0.0)] == 0.0  # the walk starts on a flat segment
    assert terrain.end > 300.0


def test_boundary_distance_is_signed():
    terrain = Terrain.flat(length=4.0)
    boundary = terrain.x0[5]
    assert terrain.boundary_distance(boundary - 0.3) == pytest.approx(-0.3)
    assert terrain.boundary_distance(boundary + 0.2) == pytest.approx(0.2)
    assert terrain.segment(boundary + 0.2) == 5


def test_locate_gives_what_segment_height_and_boundary_distance_give_bit_for_bit():
    """The physics loop's scalar path must not change a sample: same segment, same bits."""
    terrain = Terrain.generate(TerrainConfig(slope_max=8.0), 100.0, np.random.default_rng(4))
    length = terrain.length
    xs = np.concatenate(
        [
            np.random.default_rng(5).uniform(terrain.start - 10.0, terrain.end + 10.0, 2000),
            terrain.x0,  # on a boundary
            terrain.x0 + length / 2,  # half way: rounds to even
            [terrain.start - 1.0, terrain.end + 1.0, float("nan"), float("inf")],
        ]
    )
    with np.errstate(invalid="ignore"):  # numpy's own path for the positions that are not finite
        for x in xs.tolist():
            segment, height, boundary = terrain.locate(x)
            assert segment == int(terrain.segment(x))
            assert np.float64(height).tobytes() == np.float64(terrain.height(x)).tobytes()
            assert np.float64(boundary).tobytes() == np.float64(terrain.boundary_distance(x)).tobytes()
