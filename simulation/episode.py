"""One walk: the physics loop that ties biped, controller, contact, terrain and sensors together."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .biped import ACTUATED, Biped, skeleton
from .config import SimConfig
from .contact import ContactModel, contact_forces, sole_vertices
from .controller import Simbicon, advance_fsm, simbicon_torques
from .kinematics import foot_geometry, foot_states
from .sensors import force_features, state_features
from .terrain import Terrain


@dataclass
class Walk:
    """The samples of one walk and how it ended.

    ``features`` (n, 45); ``labels`` (n, 2) slope (deg) and stiffness (N/m) under the hip;
    ``t`` (n,) s; ``hip_x``, ``boundary_dist`` (n,) m; ``segment``, ``fsm_state`` (n,) int.
    ``fell`` and ``fall_time`` say whether and when it fell; samples in the last
    ``falls.drop_seconds`` before a fall are already removed.
    """

    features: np.ndarray
    labels: np.ndarray
    t: np.ndarray
    hip_x: np.ndarray
    segment: np.ndarray
    boundary_dist: np.ndarray
    fsm_state: np.ndarray
    fell: bool
    fall_time: float | None
    distance: float  # m walked forward (hip x at the end minus at the start)
    sim_seconds: float  # simulated time actually run


def initial_pose(config: SimConfig):
    """Joint positions and velocities at t = 0: right stance, left leg behind, moving forward."""
    q = [0.0] * 9
    qd = [0.0] * 9
    q[3], q[4], q[5] = -0.10, 0.14, -0.04  # right: stance, knee slightly bent, foot flat
    q[6], q[7], q[8] = 0.25, 0.30, -0.55  # left: behind, heel lifting
    qd[0] = config.gait.start_speed
    return q, qd


def _sole_offset(q, body) -> float:
    """Height (m) of the lowest sole point relative to the hip for a pose."""
    points = skeleton(q, body)
    return min(points[side]["sole"][:, 1].min() for side in ("r", "l")) - q[1]


def simulate(config: SimConfig, terrain: Terrain, seconds: float, record=None) -> Walk:
    """Walk for ``seconds`` of simulated time over ``terrain`` and return its 30 Hz samples.

    ``record``, when given, is called at every sample with the biped and the contact model (used
    to draw the walker); it must not change either.
    """
    body = config.body
    biped = Biped(body)
    try:
        controller = Simbicon(config.gait, config.gains, body)
        sole = sole_vertices(body.foot_length, body.heel_behind_ankle, body.foot_height, body.n_sole_vertices)
        contact = ContactModel(terrain, sole, config.contact.kd_ratio, config.contact.mu)
        q, qd = initial_pose(config)
        q[1] = float(terrain.height(0.0)) - _sole_offset(q, body) + 0.001
        biped.reset(q, qd)
        return _run(config, terrain, seconds, biped, controller, contact, record)
    finally:
        biped.close()


@njit(cache=True)
def physics_step(
    js,
    fsm,
    control,
    geometry,
    sole,
    ground,
    seg_length,
    kd_ratio,
    mu,
    anchor,
    touching,
    vertex_force,
    force_sum,
    totals,
    torques,
):
    """Everything between two pybullet steps that is our own maths, in one compiled call.

    Reads the joint state ``js`` (18,); fills ``totals`` (2, 4) with the contact force sums (see
    ``contact_forces``) and ``torques`` (6,); adds this step's vertex forces to ``force_sum``;
    advances the FSM. Returns, as plain floats for the pybullet calls, each foot's summed force
    (fx, fz), the point where it acts (x, z) and its normal force: one world-frame force there
    equals the vertex forces (same sum, same moment about the COM; NOTES, pitfall 5); then the 6
    torques.
    """
    com = np.empty((2, 2))
    pitch = np.empty(2)
    vel = np.empty((2, 2))
    omega = np.empty(2)
    foot_states(js, geometry, com, pitch, vel, omega)
    contact_forces(
        com, pitch, vel, omega, sole, anchor, touching, ground, seg_length, kd_ratio, mu, vertex_force, totals
    )
    force_sum += vertex_force
    point = np.empty((2, 2))
    for f in range(2):
        fx, fz, moment = totals[f, 0], totals[f, 1], totals[f, 2]
        norm2 = fx * fx + fz * fz
        # r = moment / |F|^2 * (-fz, fx) gives r_z fx - r_x fz = moment. |F| >= the summed normal
        # force whenever a vertex touches, so r stays within about a foot length.
        scale = moment / norm2 if norm2 > 0.0 else 0.0
        point[f, 0] = com[f, 0] - scale * fz
        point[f, 1] = com[f, 1] + scale * fx
    swing = 1 if fsm[0] < 2 else 0
    advance_fsm(fsm, control, totals[swing, 3])
    simbicon_torques(js, fsm, control, torques)
    return (
        totals[0, 0],
        totals[0, 1],
        point[0, 0],
        point[0, 1],
        totals[0, 3],
        totals[1, 0],
        totals[1, 1],
        point[1, 0],
        point[1, 1],
        totals[1, 3],
        (torques[0], torques[1], torques[2], torques[3], torques[4], torques[5]),
    )


def _run(config, terrain, seconds, biped, controller, contact, record) -> Walk:
    body, falls = config.body, config.falls
    dt = body.dt
    n_steps = int(round(seconds / dt))
    steps_per_second = 1.0 / dt
    rate = config.sensors.rate_hz
    block = config.sensors.force_block
    geometry = foot_geometry(body)
    js = np.zeros(18)
    torques = np.zeros(6)
    totals = contact.totals
    force_sum = np.zeros_like(contact.vertex_force)
    fsm = controller.fsm
    steps_since_sample = 0
    next_sample = 1
    next_sample_step = int(round(next_sample * steps_per_second / rate))
    rows_f, rows_l, rows_meta = [], [], []
    min_hip = falls.min_hip_height
    max_tilt = math.radians(falls.max_torso_tilt)
    fell, fall_time = False, None
    p, bid, cid = biped.p, biped.id, biped.client
    joint_ids, actuated = biped.joint_ids, list(ACTUATED)
    right_foot, left_foot = biped.foot_links
    world, torque_mode = p.WORLD_FRAME, p.TORQUE_CONTROL
    get_states, set_torques, step_sim = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
    apply_force = p.applyExternalForce
    args = (
        controller.params,
        geometry,
        contact.sole,
        contact.ground,
        terrain.length,
        contact.kd_ratio,
        contact.mu,
        contact.anchor,
        contact.touching,
        contact.vertex_force,
        force_sum,
        totals,
        torques,
    )
    states = get_states(bid, joint_ids, physicsClientId=cid)
    x_start = states[0][0]
    step = 0
    for step in range(1, n_steps + 1):
        for j in range(9):
            js[j] = states[j][0]
            js[9 + j] = states[j][1]
        rfx, rfz, rpx, rpz, r_normal, lfx, lfz, lpx, lpz, l_normal, taus = physics_step(js, fsm, *args)
        if r_normal > 0.0:
            apply_force(bid, right_foot, (rfx, 0.0, rfz), (rpx, 0.0, rpz), world, physicsClientId=cid)
        if l_normal > 0.0:
            apply_force(bid, left_foot, (lfx, 0.0, lfz), (lpx, 0.0, lpz), world, physicsClientId=cid)
        set_torques(bid, actuated, torque_mode, forces=taus, physicsClientId=cid)
        step_sim(physicsClientId=cid)
        states = get_states(bid, joint_ids, physicsClientId=cid)
        steps_since_sample += 1
        if step == next_sample_step:
            t = step * dt
            hip_x, hip_z, torso_pitch = states[0][0], states[1][0], states[2][0]
            body_com, body_pitch, body_vel, body_omega = biped.bodies()
            features = np.concatenate(
                [
                    state_features((hip_x, hip_z), body_vel[0], body_com, body_pitch, body_omega),
                    force_features(force_sum, steps_since_sample, block),
                ]
            )
            segment = int(terrain.segment(hip_x))
            rows_f.append(features)
            rows_l.append((math.degrees(terrain.slope[segment]), terrain.kp[segment]))
            rows_meta.append((t, hip_x, segment, float(terrain.boundary_distance(hip_x)), controller.fsm_state()))
            if record is not None:
                record(t, biped, contact, controller)
            force_sum[:] = 0.0
            steps_since_sample = 0
            next_sample += 1
            next_sample_step = int(round(next_sample * steps_per_second / rate))
            height = hip_z - float(terrain.height(hip_x))
            if height < min_hip or abs(torso_pitch) > max_tilt or not np.all(np.isfinite(features)):
                fell, fall_time = True, t
                break
    keep = len(rows_meta)
    if fell:
        keep = sum(1 for m in rows_meta if m[0] <= fall_time - falls.drop_seconds)
    meta = np.array(rows_meta[:keep], dtype=np.float64).reshape(-1, 5)
    n_features = len(rows_f[0]) if rows_f else 45
    return Walk(
        features=np.array(rows_f[:keep], dtype=np.float64).reshape(-1, n_features),
        labels=np.array(rows_l[:keep], dtype=np.float64).reshape(-1, 2),
        t=meta[:, 0],
        hip_x=meta[:, 1],
        segment=meta[:, 2].astype(np.int64),
        boundary_dist=meta[:, 3],
        fsm_state=meta[:, 4].astype(np.int64),
        fell=fell,
        fall_time=fall_time,
        distance=states[0][0] - x_start,
        sim_seconds=step * dt,
    )
