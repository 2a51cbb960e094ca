"""SIMBICON (Yin et al. 2007; thesis section 3.1, Tables 4.2-4.3): a 4-state FSM with PD tracking.

States (thesis numbering 1-4, stored 0-3): 1 and 2 are right stance, 3 and 4 left stance. States 1
and 3 end after ``state_duration``; states 2 and 4 end when the swing foot touches down (its normal
force exceeds ``contact_force``, which debounces a grazing or bouncing foot).

Each joint follows tau = kp * (theta_d - theta) + kd * (dtheta_d - dtheta) with dtheta_d = 0. The
swing hip tracks a world-frame target with the balance feedback theta_d = theta_d0 + cd * d + cv * v
(d: hip x minus stance-ankle x, v: hip horizontal velocity; both horizontal, also on slopes). The
torso is held at its world-frame target by a virtual torque that the stance hip realises:
tau_stance_hip = -(tau_torso + tau_swing_hip).
"""
from __future__ import annotations

import math

from .config import BodyConfig, GainsConfig, GaitConfig

# Joint-vector positions (see ``simulation.biped.JOINTS``).
HIP_X, HIP_Z, PITCH = 0, 1, 2
LEG = ((3, 4, 5), (6, 7, 8))  # (hip, knee, ankle) of the right and the left leg


class Simbicon:
    """The walking controller; ``torques`` is called once a physics step."""

    def __init__(self, gait: GaitConfig, gains: GainsConfig, body: BodyConfig):
        self.gait = gait
        self.gains = gains
        self.body = body
        self.limit = body.torque_limit
        # Targets in radians, converted once: each a (states 1/3, states 2/4) pair.
        self.torso_d = gait.rad("torso")
        self.swing_hip_d = gait.rad("swing_hip")
        self.swing_knee_d = gait.rad("swing_knee")
        self.swing_ankle_d = gait.rad("swing_ankle")
        self.stance_knee_d = gait.rad("stance_knee")
        self.stance_ankle_d = gait.rad("stance_ankle")
        self.state = 0
        self.time_in_state = 0.0

    @property
    def stance(self) -> int:
        """0 for the right leg, 1 for the left."""
        return 0 if self.state < 2 else 1

    @property
    def swing(self) -> int:
        return 1 - self.stance

    def fsm_state(self) -> int:
        """The thesis's state number, 1-4."""
        return self.state + 1

    def advance(self, dt: float, swing_normal_force: float) -> None:
        """Move the FSM forward one physics step."""
        self.time_in_state += dt
        if self.state % 2 == 0:
            if self.time_in_state >= self.gait.state_duration:
                self.state += 1
                self.time_in_state = 0.0
        elif swing_normal_force > self.gait.contact_force or self.time_in_state >= self.gait.max_contact_wait:
            self.state = (self.state + 1) % 4
            self.time_in_state = 0.0

    def stance_ankle_x(self, q) -> float:
        """Horizontal position (m) of the stance ankle, from the joint angles."""
        hip, knee, _ = LEG[self.stance]
        thigh = q[PITCH] + q[hip]
        shin = thigh + q[knee]
        return (q[HIP_X] - self.body.upper_leg_length * math.sin(thigh)
                - self.body.lower_leg_length * math.sin(shin))

    def torques(self, q, qd) -> list[float]:
        """Joint torques (N*m) for the 6 actuated joints, right hip/knee/ankle then left."""
        g = self.gains
        phase = self.state % 2
        limit = self.limit
        pitch, pitch_rate = q[PITCH], qd[PITCH]
        out = [0.0] * 6
        stance_hip, stance_knee, stance_ankle = LEG[self.stance]
        swing_hip, swing_knee, swing_ankle = LEG[self.swing]

        # Swing hip: world-frame forward angle -(pitch + hip), with the balance feedback.
        d = q[HIP_X] - self.stance_ankle_x(q)  # m
        v = qd[HIP_X]  # m/s
        theta_d = self.swing_hip_d[phase] + self.gait.cd * d + self.gait.cv * v  # rad, forward
        hip_target = -theta_d - pitch  # the same angle as a hip-joint angle
        tau_swing = g.hip_kp * (hip_target - q[swing_hip]) - g.hip_kd * (qd[swing_hip] + pitch_rate)
        tau_swing = min(limit, max(-limit, tau_swing))
        # Torso: virtual world-frame PD, realised through the stance hip.
        tau_torso = g.torso_kp * (self.torso_d[phase] - pitch) - g.torso_kd * pitch_rate
        tau_stance = min(limit, max(-limit, -(tau_torso + tau_swing)))

        def pd(joint, target, kp, kd):
            tau = kp * (target - q[joint]) - kd * qd[joint]
            return min(limit, max(-limit, tau))

        first = ACTUATED_OFFSET
        out[swing_hip - first] = tau_swing
        out[stance_hip - first] = tau_stance
        out[swing_knee - first] = pd(swing_knee, self.swing_knee_d[phase], g.knee_kp, g.knee_kd)
        out[stance_knee - first] = pd(stance_knee, self.stance_knee_d[phase], g.knee_kp, g.knee_kd)
        out[swing_ankle - first] = pd(swing_ankle, self.swing_ankle_d[phase], g.ankle_kp, g.ankle_kd)
        out[stance_ankle - first] = pd(stance_ankle, self.stance_ankle_d[phase], g.ankle_kp, g.ankle_kd)
        return out


ACTUATED_OFFSET = 3  # joint index of the first actuated joint
