"""One walk: the physics loop that ties biped, controller, contact, terrain and sensors together."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from .belief import Adaptation, BeliefSource
from .biped import ACTUATED, BODIES, Biped, skeleton
from .config import BodyConfig, SimConfig
from .contact import ANCHOR, FORCE_SUM, VERTEX_FORCE, ContactModel, contact_forces, sole_vertices
from .controller import N_OFFSETS, N_PARAMS, Simbicon, advance_fsm, simbicon_torques
from .kinematics import foot_geometry, foot_states
from .sensors import force_features, state_features
from .terrain import Terrain


@dataclass
class Walk:
    """The samples of one walk and how it ended.

    ``features`` (n, 45); ``labels`` (n, 2) slope (deg) and stiffness (N/m) under the hip;
    ``t`` (n,) s; ``hip_x``, ``boundary_dist`` (n,) m; ``segment``, ``fsm_state`` (n,) int.
    ``label_seen`` (n,) bool: whether a sole vertex of either foot touches, or has touched since
    the hip entered it, the segment under the hip (whether the hip label could be sensed yet).
    ``stance_labels`` (n, 2) slope (deg) and stiffness (N/m) of the segment under the stance foot's
    centre of mass (the right foot in FSM states 1-2, the left in 3-4).
    ``fell`` and ``fall_time`` say whether and when it fell; samples in the last
    ``falls.drop_seconds`` before a fall are already removed.
    ``belief`` (m, 2): under a belief source, the slope (deg) and stiffness (N/m) the controller
    believed after each sample it took (what the steps to the next sample walked by; NaN: no belief
    yet), for all m samples taken, those dropped before a fall included (the controller walked by
    them); ``clips`` the samples whose belief was clipped to the law's range. None and 0 when blind.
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
    label_seen: np.ndarray
    stance_labels: np.ndarray
    belief: np.ndarray | None = None
    clips: int = 0


class Sample(NamedTuple):
    """One 30 Hz sample as the walk produces it, handed to ``simulate``'s ``on_sample``.

    ``features`` (45,) in physical units, in the dataset's feature order; ``slope`` (deg) and ``kp``
    (N/m) the labels under the hip; ``hip_x`` and ``boundary_dist`` m; ``label_seen``,
    ``slope_stance`` (deg) and ``kp_stance`` (N/m) as in ``Walk``.
    """

    t: float
    features: np.ndarray
    hip_x: float
    segment: int
    boundary_dist: float
    fsm_state: int
    slope: float
    kp: float
    label_seen: bool
    slope_stance: float
    kp_stance: float


#: ``simulate``'s per-sample callback.
OnSample = Callable[[Sample], object]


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


def simulate(
    config: SimConfig,
    terrain: Terrain,
    seconds: float,
    record=None,
    on_sample: OnSample | None = None,
    belief: BeliefSource | None = None,
) -> Walk:
    """Walk for ``seconds`` of simulated time over ``terrain`` and return its 30 Hz samples.

    ``record``, when given, is called at every sample with the biped and the contact model (used
    to draw the walker); it must not change either. ``on_sample``, when given, is called with each
    ``Sample`` as it is produced, while the walk goes on (an estimator in the loop reads the stream
    through it); it must not change the sample's arrays. ``belief``, when given, is the terrain-aware
    controller's source (``belief.BeliefSource``): asked after ``on_sample`` at every sample, its
    answer moves the gait's targets (``config.adaptation``'s law) for the physics steps that follow.
    None is the blind walker.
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
        listeners = _Listeners(record, on_sample, belief, config.adaptation)
        return _run(config, terrain, seconds, biped, controller, contact, listeners)
    finally:
        biped.close()


#: Layout of the physics loop's work array: the joint state (18: positions, then velocities), the
#: torques (6), the contact force sums (2, 4), then a scratch block (8, 2) whose rows are each
#: foot's centre of mass (x, z), velocity (x, z) and the point its summed force acts at (x, z),
#: then both feet's pitch and both feet's pitch rate; then the controller's FSM state (2); then
#: the label observability's bookkeeping: the physics steps taken, the hip's segment at the last
#: step and the step it entered it; then the controller's target offsets (``N_OFFSETS``, written
#: from a belief between samples, 0.0 without one); last, one entry a terrain segment, the last
#: step a sole vertex touched it (-1: never; ``contact_forces``'s ``touched``).
JS, TORQUES, TOTALS, SCRATCH, FSM, STEPS, HIP_SEGMENT, HIP_ENTRY, OFFSETS = 0, 18, 24, 32, 48, 50, 51, 52, 53
TOUCHED = OFFSETS + N_OFFSETS
COM, VEL, POINT, PITCH, OMEGA = 0, 2, 4, 6, 7
#: Layout of its constants array: the controller's parameters, the foot geometry (4), the
#: terrain's segment length, the contact's kd ratio and friction coefficient, then the sole
#: vertices (V, 2) row by row.
GEOMETRY = N_PARAMS
SEG_LENGTH, KD_RATIO, MU, SOLE = N_PARAMS + 4, N_PARAMS + 5, N_PARAMS + 6, N_PARAMS + 7


def loop_constants(controller: Simbicon, body: BodyConfig, terrain: Terrain, contact: ContactModel) -> np.ndarray:
    """The walk's fixed numbers in one array, laid out as ``physics_step`` reads them."""
    constants = np.empty(SOLE + contact.sole.size)
    constants[:N_PARAMS] = controller.params
    constants[GEOMETRY:SEG_LENGTH] = foot_geometry(body)
    constants[SEG_LENGTH] = terrain.length
    constants[KD_RATIO] = contact.kd_ratio
    constants[MU] = contact.mu
    constants[SOLE:] = contact.sole.ravel()
    return constants


@njit(cache=True)
def physics_step(positions, velocities, constants, ground, vertex_state, touching, work):
    """Everything between two pybullet steps that is our own maths, in one compiled call.

    Reads the 9 joint positions and velocities (tuples, as pybullet gives them) into the work
    array; computes the contact forces (``contact_forces``: the anchors and touching flags in
    ``vertex_state`` and ``touching`` are updated) and adds them to the force sum in
    ``vertex_state`` (see ``ContactModel``); counts the step and notes which segments the soles
    touch and when the hip entered its segment (the work array's bookkeeping, read at each sample
    for ``label_seen``; it feeds nothing back into the physics); advances the FSM; computes the
    torques. It takes few arguments because each one costs time at every call (the bookkeeping
    lives in the work array for that reason). Returns what the pybullet calls take,
    ready made: for each foot its summed force (fx, 0, fz), the point where it acts (x, 0, z) and
    whether it touches the ground (a positive normal force); then the 6 torques. One world-frame
    force at that point equals the foot's vertex forces: the same sum and the same moment about
    the foot's centre of mass.
    """
    control = constants[:N_PARAMS]
    geometry = constants[GEOMETRY:SEG_LENGTH]
    js = work[JS:TORQUES]
    torques = work[TORQUES:TOTALS]
    totals = work[TOTALS:SCRATCH].reshape(2, 4)
    scratch = work[SCRATCH:FSM].reshape(8, 2)
    fsm = work[FSM:STEPS]
    com = scratch[COM : COM + 2]
    vel = scratch[VEL : VEL + 2]
    point = scratch[POINT : POINT + 2]
    pitch = scratch[PITCH]
    omega = scratch[OMEGA]
    sole = constants[SOLE:].reshape(-1, 2)
    anchor = vertex_state[ANCHOR]
    vertex_force = vertex_state[VERTEX_FORCE]
    force_sum = vertex_state[FORCE_SUM]
    for j in range(9):
        js[j] = positions[j]
        js[9 + j] = velocities[j]
    step = work[STEPS] + 1.0
    work[STEPS] = step
    # The hip's segment, as Terrain.segment finds it; a new one is entered at this step.
    hip_segment = math.floor((js[0] - ground[0, 0]) / constants[SEG_LENGTH])
    hip_segment = min(max(hip_segment, 0), ground.shape[1] - 1)
    if hip_segment != work[HIP_SEGMENT]:
        work[HIP_SEGMENT] = hip_segment
        work[HIP_ENTRY] = step
    foot_states(js, geometry, com, pitch, vel, omega)
    contact_forces(
        com,
        pitch,
        vel,
        omega,
        sole,
        anchor,
        touching,
        ground,
        constants[SEG_LENGTH],
        constants[KD_RATIO],
        constants[MU],
        vertex_force,
        totals,
        work[TOUCHED:],
        step,
    )
    force_sum += vertex_force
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
    simbicon_torques(js, fsm, control, work[OFFSETS:TOUCHED], torques)
    return (
        (totals[0, 0], 0.0, totals[0, 1]),
        (point[0, 0], 0.0, point[0, 1]),
        totals[0, 3] > 0.0,
        (totals[1, 0], 0.0, totals[1, 1]),
        (point[1, 0], 0.0, point[1, 1]),
        totals[1, 3] > 0.0,
        (torques[0], torques[1], torques[2], torques[3], torques[4], torques[5]),
    )


def seen_since_entry(work: np.ndarray, segment: int, step: int) -> bool:
    """Whether a sole vertex touched ``segment``, the hip's now, at a step since the hip entered it.

    ``work`` holds ``physics_step``'s bookkeeping after ``step`` steps. It saw the hip's position
    before each step: if the hip's segment there is not ``segment``, the last step took the hip
    across the boundary, and only the touches of that step count.
    """
    entry = work[HIP_ENTRY] if work[HIP_SEGMENT] == segment else step
    return bool(work[TOUCHED + segment] >= entry)


def _work_array(terrain, controller, contact) -> np.ndarray:
    """The compiled step's mutable state in one array: the controller's FSM state, the hip's segment
    and when it entered it, and when each segment was first touched (the controller and the contact
    read and write their parts through views of it from here on)."""
    work = np.zeros(TOUCHED + terrain.x0.size)
    work[FSM:STEPS] = controller.fsm
    controller.fsm = work[FSM:STEPS]
    work[HIP_SEGMENT] = -1.0  # no segment yet: the first step enters the hip's
    work[TOUCHED:] = -1.0
    contact.touched = work[TOUCHED:]
    return work


class _Listeners:
    """What hears each sample, in order: ``record`` (the drawing), ``on_sample`` (a reader of the
    stream), then the belief source, whose answer becomes the target offsets the next steps read."""

    def __init__(self, record, on_sample: OnSample | None, belief: BeliefSource | None, law) -> None:
        self.record, self.on_sample, self.belief = record, on_sample, belief
        self.adaptation = Adaptation(law) if belief is not None else None
        if belief is not None:
            belief.reset()

    def hear(self, t: float, sample: Sample, biped, contact, controller, offsets: np.ndarray) -> None:
        if self.record is not None:
            self.record(t, biped, contact, controller)
        if self.on_sample is not None:
            self.on_sample(sample)
        if self.belief is not None and self.adaptation is not None:
            self.adaptation.take(self.belief.update(sample), offsets)


def _run(config, terrain, seconds, biped, controller, contact, listeners: _Listeners) -> Walk:
    body, falls = config.body, config.falls
    dt = body.dt
    n_steps = int(round(seconds / dt))
    steps_per_second = 1.0 / dt
    rate = config.sensors.rate_hz
    force_sum = contact.force_sum
    work = _work_array(terrain, controller, contact)
    samples = _SampleLog(terrain, controller, work, force_sum, config.sensors.force_block)
    min_hip, max_tilt = falls.min_hip_height, math.radians(falls.max_torso_tilt)
    fell, fall_time = False, None
    p, bid, cid = biped.p, biped.id, biped.client
    joint_ids, actuated = biped.joint_ids, list(ACTUATED)
    right_foot, left_foot = biped.foot_links
    world, torque_mode = p.WORLD_FRAME, p.TORQUE_CONTROL
    get_states, set_torques, step_sim = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
    apply_force = p.applyExternalForce
    args = (
        loop_constants(controller, body, terrain, contact),
        contact.ground,
        contact.vertex_state,
        contact.touching,
        work,
    )
    states = get_states(bid, joint_ids, physicsClientId=cid)
    x_start = states[0][0]
    step, next_sample = 0, 1
    while step < n_steps:
        # The steps up to the next sample (or the end), then the sample.
        sample_step = int(round(next_sample * steps_per_second / rate))
        first = step + 1
        last = min(sample_step, n_steps)
        if last < first:  # a sample rate above the physics rate: no more samples, as before
            last = n_steps
        for _ in range(last - first + 1):
            positions, velocities, _, _ = zip(*states)  # pybullet's (position, velocity, reaction, torque)s
            r_force, r_point, r_touches, l_force, l_point, l_touches, taus = physics_step(positions, velocities, *args)
            if r_touches:
                apply_force(bid, right_foot, r_force, r_point, world, physicsClientId=cid)
            if l_touches:
                apply_force(bid, left_foot, l_force, l_point, world, physicsClientId=cid)
            set_torques(bid, actuated, torque_mode, forces=taus, physicsClientId=cid)
            step_sim(physicsClientId=cid)
            states = get_states(bid, joint_ids, physicsClientId=cid)
        step = last
        if step != sample_step:
            break  # the walk ended between two samples
        t = step * dt
        sample, ground = samples.take(t, step, step - first + 1, states, biped)
        listeners.hear(t, sample, biped, contact, controller, work[OFFSETS:TOUCHED])  # read from the next step on
        samples.believed(listeners.adaptation)
        force_sum[:] = 0.0
        next_sample += 1
        hip_z, torso_pitch = states[1][0], states[2][0]
        if hip_z - ground < min_hip or abs(torso_pitch) > max_tilt or not np.all(np.isfinite(sample.features)):
            fell, fall_time = True, t
            break
    return samples.walk(fell, fall_time, falls.drop_seconds, distance=states[0][0] - x_start, sim_seconds=step * dt)


class _SampleLog:
    """A walk's per-sample bookkeeping: at each sample its features (the body's state and the foot
    forces summed since the last sample), the labels under the hip and the stance foot, where the hip
    is, and whether its label could be sensed; kept in rows until the walk is built."""

    def __init__(self, terrain, controller, work: np.ndarray, force_sum: np.ndarray, block: int):
        self.terrain, self.controller, self.work = terrain, controller, work
        self.force_sum, self.block = force_sum, block
        self.kp = terrain.kp.tolist()
        self.slope_deg = [math.degrees(a) for a in terrain.slope.tolist()]
        self.stance_body = (BODIES.index("r_foot"), BODIES.index("l_foot"))
        self.features: list[np.ndarray] = []
        self.labels: list[tuple] = []
        self.meta: list[tuple] = []
        self.seen: list[bool] = []
        self.stance: list[tuple] = []
        self.beliefs: list[tuple[float, float]] = []
        self.clips = 0

    def believed(self, adaptation: Adaptation | None) -> None:
        """Keep the belief in force after the last sample taken (None: a blind walk keeps none)."""
        if adaptation is not None:
            self.beliefs.append(adaptation.belief)
            self.clips = adaptation.clips

    def take(self, t: float, step: int, steps: int, states, biped) -> tuple[Sample, float]:
        """The sample at physics step ``step`` (``steps`` of them since the last), kept; and the
        ground's height under the hip (for the fall check)."""
        terrain = self.terrain
        hip_x, hip_z = states[0][0], states[1][0]
        body_com, body_pitch, body_vel, body_omega = biped.bodies()
        features = np.concatenate(
            [
                state_features((hip_x, hip_z), body_vel[0], body_com, body_pitch, body_omega),
                force_features(self.force_sum, steps, self.block),
            ]
        )
        segment, ground, boundary = terrain.locate(hip_x)
        labels = (math.degrees(terrain.slope[segment]), terrain.kp[segment])
        fsm_state = self.controller.fsm_state()
        label_seen = seen_since_entry(self.work, segment, step)
        stance_x = body_com[self.stance_body[0 if fsm_state <= 2 else 1], 0]
        stance_segment = terrain.locate(stance_x)[0]
        stance_labels = (self.slope_deg[stance_segment], self.kp[stance_segment])
        self.features.append(features)
        self.labels.append(labels)
        self.meta.append((t, hip_x, segment, boundary, fsm_state))
        self.seen.append(label_seen)
        self.stance.append(stance_labels)
        where = (hip_x, int(segment), float(boundary), int(fsm_state))
        return Sample(t, features, *where, *labels, label_seen, *stance_labels), ground

    def walk(self, fell: bool, fall_time: float | None, drop_seconds: float, *, distance, sim_seconds) -> Walk:
        """The walk from the kept samples; after a fall, those of its last ``drop_seconds`` left out."""
        keep = len(self.meta)
        if fell and fall_time is not None:
            cut = fall_time - drop_seconds
            keep = len([m for m in self.meta if m[0] <= cut])
        meta = np.array(self.meta[:keep], dtype=np.float64).reshape(-1, 5)
        n_features = len(self.features[0]) if self.features else 45
        return Walk(
            features=np.array(self.features[:keep], dtype=np.float64).reshape(-1, n_features),
            labels=np.array(self.labels[:keep], dtype=np.float64).reshape(-1, 2),
            t=meta[:, 0],
            hip_x=meta[:, 1],
            segment=meta[:, 2].astype(np.int64),
            boundary_dist=meta[:, 3],
            fsm_state=meta[:, 4].astype(np.int64),
            fell=fell,
            fall_time=fall_time,
            distance=distance,
            sim_seconds=sim_seconds,
            label_seen=np.array(self.seen[:keep], dtype=np.bool_),
            stance_labels=np.array(self.stance[:keep], dtype=np.float64).reshape(-1, 2),
            belief=np.array(self.beliefs, dtype=np.float64).reshape(-1, 2) if self.beliefs else None,
            clips=self.clips,
        )
