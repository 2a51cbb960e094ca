"""The walker walks: 20 s on flat ground and over a +-5 degree chunk, forward, without falling."""

import math

import numpy as np
import pytest

from walkbench.simulation.config import SimConfig
from walkbench.simulation.terrain import Terrain
from walkbench.simulation.walking import simulate


def _chunked(slope_deg: float, kp: float) -> Terrain:
    pattern = [0.0, slope_deg, 0.0, -slope_deg]
    slopes = np.radians(np.array(pattern * 8))
    return Terrain.from_segments(slopes, np.full(slopes.size, kp), 4.0, -2.0)


@pytest.mark.parametrize(
    "terrain",
    [
        pytest.param(Terrain.flat(2000.0), id="flat"),
        pytest.param(_chunked(5.0, 1000.0), id="up-5-soft"),
        pytest.param(_chunked(-5.0, 3000.0), id="down-5-stiff"),
    ],
)
def test_walks_twenty_seconds_forward(terrain):
    walk = simulate(SimConfig(), terrain, 20.0)
    assert not walk.fell
    assert walk.sim_seconds == pytest.approx(20.0)
    assert walk.distance / walk.sim_seconds > 0.8  # m/s: walking, not standing or shuffling
    assert np.all(np.diff(walk.hip_x[::30]) > 0)  # forward progress every second
    crossed = {math.degrees(terrain.slope[s]) for s in set(walk.segment.tolist())}
    if terrain.slope.any():
        assert {0.0, 5.0, -5.0} <= {round(c, 6) for c in crossed}
