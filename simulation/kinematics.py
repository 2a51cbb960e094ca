"""Planar forward kinematics of the feet from the joint state, compiled for the physics loop.

Computing the feet from the 9 joint positions and velocities is exact (they are the model's
generalised coordinates), costs less than asking pybullet for link states, and is never a step
old (pybullet's link states are those of its last forward-kinematics pass, the previous step's
unless it is asked to compute them again).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .config import BodyConfig

# Indices into the geometry array made by ``foot_geometry``.
UPPER, LOWER, FOOT_COM_X, FOOT_COM_Z = range(4)


def foot_geometry(body: BodyConfig) -> np.ndarray:
    """Leg lengths and the foot's centre of mass in the ankle frame (m), as the kernel reads them."""
    return np.array(
        [
            body.upper_leg_length,
            body.lower_leg_length,
            body.foot_length / 2.0 - body.heel_behind_ankle,
            -body.foot_height / 2.0,
        ]
    )


@njit(cache=True)
def foot_states(js, geometry, com, pitch, vel, omega):
    """Fill both feet's centre of mass (2, 2), pitch (2,), velocity (2, 2) and rate (2,).

    ``js`` (18,) is the joint positions then velocities in ``walkbench.simulation.biped.JOINTS`` order.
    """
    hip_x, hip_z, body_pitch = js[0], js[1], js[2]
    hip_vx, hip_vz, body_rate = js[9], js[10], js[11]
    upper, lower = geometry[UPPER], geometry[LOWER]
    cx, cz = geometry[FOOT_COM_X], geometry[FOOT_COM_Z]
    for leg in range(2):
        j = 3 + 3 * leg
        a1 = body_pitch + js[j]
        a2 = a1 + js[j + 1]
        a3 = a2 + js[j + 2]
        w1 = body_rate + js[9 + j]
        w2 = w1 + js[10 + j]
        w3 = w2 + js[11 + j]
        s1, c1 = math.sin(a1), math.cos(a1)
        s2, c2 = math.sin(a2), math.cos(a2)
        s3, c3 = math.sin(a3), math.cos(a3)
        # Segments point down their link at angle a: direction (-sin a, -cos a).
        ankle_x = hip_x - upper * s1 - lower * s2
        ankle_z = hip_z - upper * c1 - lower * c2
        ankle_vx = hip_vx - upper * c1 * w1 - lower * c2 * w2
        ankle_vz = hip_vz + upper * s1 * w1 + lower * s2 * w2
        # Foot frame rotated by a3 about +y: (x, z) -> (x cos + z sin, -x sin + z cos).
        com[leg, 0] = ankle_x + cx * c3 + cz * s3
        com[leg, 1] = ankle_z - cx * s3 + cz * c3
        vel[leg, 0] = ankle_vx + (-cx * s3 + cz * c3) * w3
        vel[leg, 1] = ankle_vz + (-cx * c3 - cz * s3) * w3
        pitch[leg] = a3
        omega[leg] = w3
