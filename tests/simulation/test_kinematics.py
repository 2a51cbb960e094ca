"""The compiled foot kinematics agree with pybullet's own link states."""

import numpy as np

from walkbench.simulation.biped import Biped
from walkbench.simulation.config import BodyConfig
from walkbench.simulation.kinematics import foot_geometry, foot_states


def test_feet_from_joint_state_match_pybullet():
    body = BodyConfig()
    biped = Biped(body)
    rng = np.random.default_rng(0)
    try:
        for _ in range(5):
            q = [rng.uniform(-1, 1), rng.uniform(0.5, 1.5), rng.uniform(-0.4, 0.4), *rng.uniform(-0.6, 0.6, 6)]
            q[4], q[7] = abs(q[4]), abs(q[7])  # knees flex one way
            qd = rng.normal(0, 2, 9).tolist()
            biped.reset(q, qd)
            com, pitch, vel, omega = np.zeros((2, 2)), np.zeros(2), np.zeros((2, 2)), np.zeros(2)
            foot_states(np.array(q + qd), foot_geometry(body), com, pitch, vel, omega)
            expected = [np.zeros((2, 2)), np.zeros(2), np.zeros((2, 2)), np.zeros(2)]
            biped.feet(*expected)
            for ours, theirs in zip((com, pitch, vel, omega), expected):
                assert np.allclose(ours, theirs, atol=1e-9)
    finally:
        biped.close()
