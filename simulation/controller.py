"""SIMBICON (Yin et al. 2007; thesis section 3.1, Tables 4.2-4.3): a 4-state FSM with PD tracking.

States (thesis numbering 1-4, stored 0-3): 1 and 2 are right stance, 3 and 4 left stance. States 1
and 3 end after ``state_duration``; states 2 and 4 end when the swing foot touches down (its normal
force exceeds ``contact_force``, which debounces a grazing or bouncing foot).

Each joint follows tau = kp * (theta_d - theta) + kd * (dtheta_d - dtheta) with dtheta_d = 0. The
swing hip tracks a world-frame target with the balance feedback theta_d = theta_d0 + cd * d + cv * v
(d: hip x minus stance-ankle x, v: hip horizontal velocity; both horizontal, also on slopes). The
torso is held at its world-frame target by a virtual torque that the stance hip realises:
tau_stance_hip = -(tau_torso + tau_swing_hip). Every torque is clipped to the 300 N*m limit.

The per-step maths is compiled (numba) and reads its numbers from one flat array; ``Simbicon`` packs
that array from the typed configs and holds the FSM state. The terrain-aware controller adds
``offsets`` to five of the targets (``OFFSET_*``: torso, swing hip, swing ankle, stance knee, stance
ankle; rad, both states of a pair); a walk without a belief keeps them 0.0, and ``x + 0.0`` is ``x``,
so its torques are the blind controller's bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .config import BodyConfig, GainsConfig, GaitConfig

# Layout of the parameter array. Pairs are (states 1/3, states 2/4); angles in rad.
(
    DT,
    DURATION,
    CONTACT_FORCE,
    MAX_WAIT,
    CD,
    CV,
    TORSO,
    SWING_HIP,
    SWING_KNEE,
    SWING_ANKLE,
    STANCE_KNEE,
    STANCE_ANKLE,
) = (0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 14, 16)
(TORSO_KP, TORSO_KD, HIP_KP, HIP_KD, KNEE_KP, KNEE_KD, ANKLE_KP, ANKLE_KD, LIMIT, UPPER_LEG, LOWER_LEG) = range(18, 29)
N_PARAMS = 29
# FSM array: current state (0-3) and the time spent in it (s).
STATE, TIME = 0, 1
# Offsets array (rad), added to the targets of both states: written between samples from a belief.
OFFSET_TORSO, OFFSET_SWING_HIP, OFFSET_SWING_ANKLE, OFFSET_STANCE_KNEE, OFFSET_STANCE_ANKLE = range(5)
N_OFFSETS = 5


def controller_params(gait: GaitConfig, gains: GainsConfig, body: BodyConfig) -> np.ndarray:
    """The flat parameter array the kernels read, converted to radians in this one place."""
    params = np.zeros(N_PARAMS)
    params[DT] = body.dt
    params[DURATION] = gait.state_duration
    params[CONTACT_FORCE] = gait.contact_force
    params[MAX_WAIT] = gait.max_contact_wait
    params[CD] = gait.cd
    params[CV] = gait.cv
    for index, name in (
        (TORSO, "torso"),
        (SWING_HIP, "swing_hip"),
        (SWING_KNEE, "swing_knee"),
        (SWING_ANKLE, "swing_ankle"),
        (STANCE_KNEE, "stance_knee"),
        (STANCE_ANKLE, "stance_ankle"),
    ):
        params[index : index + 2] = gait.rad(name)
    params[TORSO_KP : ANKLE_KD + 1] = (
        gains.torso_kp,
        gains.torso_kd,
        gains.hip_kp,
        gains.hip_kd,
        gains.knee_kp,
        gains.knee_kd,
        gains.ankle_kp,
        gains.ankle_kd,
    )
    params[LIMIT] = body.torque_limit
    params[UPPER_LEG] = body.upper_leg_length
    params[LOWER_LEG] = body.lower_leg_length
    return params


@njit(cache=True)
def advance_fsm(fsm, params, swing_normal_force):
    """Move the FSM forward one physics step (in place)."""
    fsm[TIME] += params[DT]
    state = int(fsm[STATE])
    if state % 2 == 0:
        if fsm[TIME] >= params[DURATION]:
            fsm[STATE] = state + 1
            fsm[TIME] = 0.0
    elif swing_normal_force > params[CONTACT_FORCE] or fsm[TIME] >= params[MAX_WAIT]:
        fsm[STATE] = (state + 1) % 4
        fsm[TIME] = 0.0


@njit(cache=True)
def _clip(value, limit):
    return min(limit, max(-limit, value))


@njit(cache=True)
def simbicon_torques(js, fsm, params, offsets, torques):
    """Fill ``torques`` (6,): right hip, knee, ankle, then left, from the joint state ``js`` (18,)
    and the targets of ``params`` plus ``offsets`` (``N_OFFSETS``,)."""
    state = int(fsm[STATE])
    phase = state % 2
    stance = 0 if state < 2 else 1
    swing = 1 - stance
    limit = params[LIMIT]
    pitch, pitch_rate = js[2], js[11]
    st_hip, st_knee, st_ankle = 3 + 3 * stance, 4 + 3 * stance, 5 + 3 * stance
    sw_hip, sw_knee, sw_ankle = 3 + 3 * swing, 4 + 3 * swing, 5 + 3 * swing

    # Balance feedback: d from the stance ankle to the hip, v the hip's horizontal velocity.
    thigh = pitch + js[st_hip]
    shin = thigh + js[st_knee]
    d = params[UPPER_LEG] * math.sin(thigh) + params[LOWER_LEG] * math.sin(shin)  # m
    v = js[9]  # m/s
    # rad, forward, world frame; the offset is added first, so that 0.0 leaves the sum's bits as they were
    theta_d = params[SWING_HIP + phase] + offsets[OFFSET_SWING_HIP] + params[CD] * d + params[CV] * v
    hip_target = -theta_d - pitch  # the world-frame forward angle -(pitch + hip) as a hip angle
    tau_swing = _clip(
        params[HIP_KP] * (hip_target - js[sw_hip]) - params[HIP_KD] * (js[9 + sw_hip] + pitch_rate), limit
    )
    torso_target = params[TORSO + phase] + offsets[OFFSET_TORSO]
    tau_torso = params[TORSO_KP] * (torso_target - pitch) - params[TORSO_KD] * pitch_rate
    torques[sw_hip - 3] = tau_swing
    torques[st_hip - 3] = _clip(-(tau_torso + tau_swing), limit)
    for joint, target, kp, kd in (
        (sw_knee, params[SWING_KNEE + phase], params[KNEE_KP], params[KNEE_KD]),
        (st_knee, params[STANCE_KNEE + phase] + offsets[OFFSET_STANCE_KNEE], params[KNEE_KP], params[KNEE_KD]),
        (sw_ankle, params[SWING_ANKLE + phase] + offsets[OFFSET_SWING_ANKLE], params[ANKLE_KP], params[ANKLE_KD]),
        (st_ankle, params[STANCE_ANKLE + phase] + offsets[OFFSET_STANCE_ANKLE], params[ANKLE_KP], params[ANKLE_KD]),
    ):
        torques[joint - 3] = _clip(kp * (target - js[joint]) - kd * js[9 + joint], limit)


class Simbicon:
    """The walking controller's parameters and FSM state, for the compiled physics loop."""

    def __init__(self, gait: GaitConfig, gains: GainsConfig, body: BodyConfig):
        self.params = controller_params(gait, gains, body)
        self.fsm = np.zeros(2)

    def fsm_state(self) -> int:
        """The thesis's state number, 1-4."""
        return int(self.fsm[STATE]) + 1
