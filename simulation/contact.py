"""The spring-damper ground contact of section 3.2, one compiled kernel for both feet.

Each sole vertex in contact is tied by a spring and damper to its point of first contact Cp:

    F = kp * (Cp - P) - kd * dP/dt,    kd = kd_ratio * kp            (section 3.2, 4.1.1)

The normal component never pulls the foot down (F_n >= 0). The tangential component is clipped to
the friction cone |F_t| <= mu * F_n, and when it is clipped Cp slides along the ground until the
spring alone gives the clipped force (so Cp trails a sliding vertex; an anchor that also absorbed
the damping term would run ahead of it and push the foot along its slip). Cp is forgotten when the
vertex leaves the ground. The ground under a vertex is the terrain segment it is over (its slope
and its kp). Everything is planar: world x forward, z up, rotations about +y (positive = toe down
for a foot).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def contact_forces(
    com,
    pitch,
    vel,
    omega,
    sole,
    anchor,
    touching,
    ground,
    seg_length,
    kd_ratio,
    mu,
    vertex_force,
    totals,
    touched,
    step,
):
    """Compute and sum the vertex forces of every foot for one physics step, and note which segments are touched.

    Shapes (``F`` feet, ``V`` vertices a sole, ``S`` terrain segments):
    com (F, 2) foot centre of mass (x, z) in m; pitch (F,) rad; vel (F, 2) m/s; omega (F,) rad/s;
    sole (V, 2) vertex offsets from the centre of mass in the foot frame (m);
    anchor (F, V, 2) contact points Cp, updated in place; touching (F, V) bool, updated in place;
    ground (6, S) the terrain's segments, as ``ground_rows`` lays them out.
    Outputs, overwritten: vertex_force (F, V, 2) world-frame (fx, fz) in N;
    totals (F, 4): summed fx, fz (N), torque about the centre of mass (N*m, about +y), normal force (N).
    touched (S,): ``step`` is written at every segment a vertex touches (is below its ground) in
    this step, so it holds the last step each segment was touched (the walk's label observability).
    """
    n_feet = com.shape[0]
    n_vertices = sole.shape[0]
    seg_x0, seg_h0, seg_kp = ground[0], ground[1], ground[2]
    seg_cos, seg_sin, seg_tan = ground[3], ground[4], ground[5]
    n_segments = seg_x0.shape[0]
    for f in range(n_feet):
        c = math.cos(pitch[f])
        s = math.sin(pitch[f])
        fx_sum = 0.0
        fz_sum = 0.0
        torque = 0.0
        normal_sum = 0.0
        for v in range(n_vertices):
            # Vertex offset from the centre of mass in the world frame, its position and velocity.
            rx = sole[v, 0] * c + sole[v, 1] * s
            rz = -sole[v, 0] * s + sole[v, 1] * c
            px = com[f, 0] + rx
            pz = com[f, 1] + rz
            vx = vel[f, 0] + omega[f] * rz
            vz = vel[f, 1] - omega[f] * rx
            i = int(math.floor((px - seg_x0[0]) / seg_length))
            if i < 0:
                i = 0
            elif i >= n_segments:
                i = n_segments - 1
            ct = seg_cos[i]
            st = seg_sin[i]
            height = seg_h0[i] + (px - seg_x0[i]) * seg_tan[i]
            depth = ct * (pz - height)  # signed distance along the ground normal n = (-st, ct)
            if depth >= 0.0:
                touching[f, v] = False
                vertex_force[f, v, 0] = 0.0
                vertex_force[f, v, 1] = 0.0
                continue
            touched[i] = step
            if not touching[f, v]:
                # Point of first contact: the vertex projected onto the ground.
                anchor[f, v, 0] = px + depth * st
                anchor[f, v, 1] = pz - depth * ct
                touching[f, v] = True
            kp = seg_kp[i]
            kd = kd_ratio * kp
            fx = kp * (anchor[f, v, 0] - px) - kd * vx
            fz = kp * (anchor[f, v, 1] - pz) - kd * vz
            f_normal = -fx * st + fz * ct
            f_tangent = fx * ct + fz * st
            if f_normal < 0.0:
                f_normal = 0.0  # never pull the foot into the ground
            limit = mu * f_normal
            if abs(f_tangent) > limit:
                f_tangent = limit if f_tangent > 0.0 else -limit
                # Slide Cp along the ground until its spring alone gives the clipped force: Cp
                # then trails the sliding vertex and the stored stretch resists the slip.
                wanted = f_tangent / kp
                current = (anchor[f, v, 0] - px) * ct + (anchor[f, v, 1] - pz) * st
                anchor[f, v, 0] += (wanted - current) * ct
                anchor[f, v, 1] += (wanted - current) * st
            fx = -f_normal * st + f_tangent * ct
            fz = f_normal * ct + f_tangent * st
            vertex_force[f, v, 0] = fx
            vertex_force[f, v, 1] = fz
            fx_sum += fx
            fz_sum += fz
            torque += rz * fx - rx * fz
            normal_sum += f_normal
        totals[f, 0] = fx_sum
        totals[f, 1] = fz_sum
        totals[f, 2] = torque
        totals[f, 3] = normal_sum


def ground_rows(terrain) -> np.ndarray:
    """The terrain as the kernel reads it, (6, S): start x, start height, kp, cos, sin, tan of the slope."""
    return np.ascontiguousarray(
        np.stack([terrain.x0, terrain.h0, terrain.kp, terrain.cos_slope, terrain.sin_slope, terrain.tan_slope])
    )


def sole_vertices(foot_length: float, heel_behind_ankle: float, foot_height: float, n: int):
    """Evenly spaced sole points, heel to toe, as offsets from the foot's centre of mass, (n, 2)."""
    x = np.linspace(-heel_behind_ankle, foot_length - heel_behind_ankle, n)
    com_x = foot_length / 2.0 - heel_behind_ankle
    return np.stack([x - com_x, np.full(n, -foot_height / 2.0)], axis=1)


#: The parts of ``ContactModel.vertex_state``: contact points Cp, vertex forces, their sum over steps.
ANCHOR, VERTEX_FORCE, FORCE_SUM = 0, 1, 2


class ContactModel:
    """Per-walk contact state (anchors, who touches) and reusable buffers for ``contact_forces``."""

    def __init__(self, terrain, sole: np.ndarray, kd_ratio: float, mu: float, n_feet: int = 2):
        self.terrain = terrain
        self.ground = ground_rows(terrain)
        self.sole = np.ascontiguousarray(sole, dtype=np.float64)
        self.kd_ratio = float(kd_ratio)
        self.mu = float(mu)
        n_vertices = self.sole.shape[0]
        # The per-vertex arrays in one block (the physics loop passes it to its kernel as one
        # array): the anchors, the forces, and the forces summed since ``force_sum`` was last
        # zeroed (the physics loop adds each step's forces for the force sensors).
        self.vertex_state = np.zeros((3, n_feet, n_vertices, 2))
        self.anchor = self.vertex_state[ANCHOR]
        self.vertex_force = self.vertex_state[VERTEX_FORCE]
        self.force_sum = self.vertex_state[FORCE_SUM]
        self.touching = np.zeros((n_feet, n_vertices), dtype=np.bool_)
        self.totals = np.zeros((n_feet, 4))
        # The last step (counted by ``step`` calls) a vertex touched each segment; -1: never.
        self.touched = np.full(self.ground.shape[1], -1.0)
        self.steps = 0

    def step(self, com, pitch, vel, omega) -> np.ndarray:
        """Forces for the current foot states; returns ``totals`` (F, 4), see ``contact_forces``."""
        self.steps += 1
        contact_forces(
            com,
            pitch,
            vel,
            omega,
            self.sole,
            self.anchor,
            self.touching,
            self.ground,
            self.terrain.length,
            self.kd_ratio,
            self.mu,
            self.vertex_force,
            self.totals,
            self.touched,
            float(self.steps),
        )
        return self.totals
