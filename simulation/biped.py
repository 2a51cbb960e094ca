"""The planar 7-body biped of Table 4.1 as a pybullet multibody.

The model is kept in the sagittal plane by its root: prismatic x, prismatic z, then a revolute pitch
joint at the hip, whose child is the torso. So the first three joint positions are the hip's x and
z (m) and the torso's pitch (rad). All rotations are about +y: hip positive = extension, knee
positive = flexion, ankle positive = toe down, pitch positive = forward lean.

pybullet's own collision is not used (the bodies have no collision shapes); the ground acts only
through ``walkbench.simulation.contact``. Inertias come from the generated model file (pybullet would otherwise
compute its own from collision shapes, which there are none of), and pybullet's default joint motors
and link damping are switched off (a velocity motor on every joint holds it still, and the damping
slows every link: both are forces the model does not have).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
import tempfile
from typing import Any

import numpy as np

from .config import BodyConfig

#: Joint names in pybullet's joint order, and the 7 bodies in the order the sensors list them.
JOINTS = ("root_x", "root_z", "root_pitch", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle")
BODIES = ("torso", "r_upper_leg", "l_upper_leg", "r_lower_leg", "l_lower_leg", "r_foot", "l_foot")
ACTUATED = (3, 4, 5, 6, 7, 8)  # joint indices that take torques
#: Joint limits (rad): hip flexion is negative, knee flexion positive, ankle toe-down positive.
LIMITS = {"hip": (-2.2, 1.0), "knee": (0.0, 2.6), "ankle": (-1.0, 1.0)}


def _box_inertia_yy(mass: float, along_x: float, along_z: float) -> float:
    return mass * (along_x**2 + along_z**2) / 12.0


def _link(name: str, mass: float, com, iyy: float) -> str:
    x, z = com
    return (
        f'<link name="{name}"><inertial><origin xyz="{x} 0 {z}"/><mass value="{mass}"/>'
        f'<inertia ixx="{iyy}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{iyy}"/></inertial></link>'
    )


def _joint(name: str, kind: str, parent: str, child: str, origin_z: float, axis: str, limits=None) -> str:
    limit = ""
    if limits is not None:
        limit = f'<limit lower="{limits[0]}" upper="{limits[1]}" effort="1000" velocity="100"/>'
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 {origin_z}"/><axis xyz="{axis}"/>{limit}</joint>'
    )


def urdf(body: BodyConfig) -> str:
    """The model file: the root chain, the torso and two 3-link legs."""
    b = body
    tiny = 1e-6
    parts = [
        '<?xml version="1.0"?><robot name="walkbench_biped">',
        _link("world", 0.0, (0, 0), 0.0),
        _link("slide_x", 1e-3, (0, 0), tiny),
        _link("slide_z", 1e-3, (0, 0), tiny),
        _link(
            "torso", b.torso_mass, (0, b.torso_length / 2), _box_inertia_yy(b.torso_mass, b.torso_depth, b.torso_length)
        ),
        _joint("root_x", "prismatic", "world", "slide_x", 0.0, "1 0 0", (-1e4, 1e4)),
        _joint("root_z", "prismatic", "slide_x", "slide_z", 0.0, "0 0 1", (-1e4, 1e4)),
        _joint("root_pitch", "continuous", "slide_z", "torso", 0.0, "0 1 0"),
    ]
    foot_com_x = b.foot_length / 2 - b.heel_behind_ankle
    for side in ("r", "l"):
        parts += [
            _link(
                f"{side}_upper_leg",
                b.upper_leg_mass,
                (0, -b.upper_leg_length / 2),
                _box_inertia_yy(b.upper_leg_mass, b.limb_depth, b.upper_leg_length),
            ),
            _link(
                f"{side}_lower_leg",
                b.lower_leg_mass,
                (0, -b.lower_leg_length / 2),
                _box_inertia_yy(b.lower_leg_mass, b.limb_depth, b.lower_leg_length),
            ),
            _link(
                f"{side}_foot",
                b.foot_mass,
                (foot_com_x, -b.foot_height / 2),
                _box_inertia_yy(b.foot_mass, b.foot_length, b.foot_height),
            ),
            _joint(f"{side}_hip", "revolute", "torso", f"{side}_upper_leg", 0.0, "0 1 0", LIMITS["hip"]),
            _joint(
                f"{side}_knee",
                "revolute",
                f"{side}_upper_leg",
                f"{side}_lower_leg",
                -b.upper_leg_length,
                "0 1 0",
                LIMITS["knee"],
            ),
            _joint(
                f"{side}_ankle",
                "revolute",
                f"{side}_lower_leg",
                f"{side}_foot",
                -b.lower_leg_length,
                "0 1 0",
                LIMITS["ankle"],
            ),
        ]
    parts.append("</robot>")
    return "".join(parts)


def foot_urdf(body: BodyConfig, mass: float) -> str:
    """A lone foot of ``mass`` kg on the same planar root, for checking the contact model."""
    b = body
    return "".join(
        [
            '<?xml version="1.0"?><robot name="walkbench_foot">',
            _link("world", 0.0, (0, 0), 0.0),
            _link("slide_x", 1e-3, (0, 0), 1e-6),
            _link("slide_z", 1e-3, (0, 0), 1e-6),
            _link("foot", mass, (0, 0), _box_inertia_yy(mass, b.foot_length, b.foot_height)),
            _joint("root_x", "prismatic", "world", "slide_x", 0.0, "1 0 0", (-1e4, 1e4)),
            _joint("root_z", "prismatic", "slide_x", "slide_z", 0.0, "0 0 1", (-1e4, 1e4)),
            _joint("root_pitch", "continuous", "slide_z", "foot", 0.0, "0 1 0"),
            "</robot>",
        ]
    )


@contextlib.contextmanager
def _quiet():
    """pybullet prints build and loader lines on the C streams; keep them out of the user's output."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:
        yield
        return
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
        os.dup2(devnull.fileno(), 2)
        try:
            yield
        finally:
            with contextlib.suppress(Exception):
                ctypes.CDLL(None).fflush(None)
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


def load_model(p, client: int, text: str) -> int:
    """Load a model file's text into a client, with inertias from the file and no motors or damping.

    Written to a file of its own each time: processes sharing one file crash loadURDF.
    """
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as handle:
        handle.write(text)
        path = handle.name
    try:
        with _quiet():
            body_id = p.loadURDF(path, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
    finally:
        os.unlink(path)
    for j in range(p.getNumJoints(body_id, physicsClientId=client)):
        # Every joint, the root's too, has a default velocity motor that holds it.
        p.setJointMotorControl2(body_id, j, p.VELOCITY_CONTROL, force=0, physicsClientId=client)
    for link in range(-1, p.getNumJoints(body_id, physicsClientId=client)):
        p.changeDynamics(body_id, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=client)
    return body_id


def skeleton(q, body: BodyConfig) -> dict:
    """Planar joint and sole points (x, z) of a pose, from the 9 joint positions (for drawing).

    Returns ``hip``, ``neck`` and, per leg ``r`` / ``l``, ``knee``, ``ankle`` and ``sole`` (V, 2).
    """
    hip = np.array([q[0], q[1]])
    pitch = q[2]
    points: dict[str, Any] = {
        "hip": hip,
        "neck": hip + body.torso_length * np.array([math.sin(pitch), math.cos(pitch)]),
    }
    x = np.linspace(-body.heel_behind_ankle, body.foot_length - body.heel_behind_ankle, body.n_sole_vertices)
    for side, (j_hip, j_knee, j_ankle) in (("r", (3, 4, 5)), ("l", (6, 7, 8))):
        thigh = pitch + q[j_hip]
        shin = thigh + q[j_knee]
        foot = shin + q[j_ankle]
        knee = hip + body.upper_leg_length * np.array([-math.sin(thigh), -math.cos(thigh)])
        ankle = knee + body.lower_leg_length * np.array([-math.sin(shin), -math.cos(shin)])
        z = -body.foot_height
        sole = np.column_stack(
            [ankle[0] + x * math.cos(foot) + z * math.sin(foot), ankle[1] - x * math.sin(foot) + z * math.cos(foot)]
        )
        points[side] = {"knee": knee, "ankle": ankle, "sole": sole}
    return points


def import_pybullet():
    with _quiet():
        import pybullet
    return pybullet


class Biped:
    """One biped in its own pybullet physics client (DIRECT mode, no GUI)."""

    def __init__(self, body: BodyConfig):
        p = import_pybullet()
        self.p = p
        self.body = body
        self.client = p.connect(p.DIRECT)
        p.setGravity(0, 0, -body.gravity, physicsClientId=self.client)
        p.setTimeStep(body.dt, physicsClientId=self.client)
        self.id = load_model(p, self.client, urdf(body))
        names = [
            p.getJointInfo(self.id, j, physicsClientId=self.client)[1].decode()
            for j in range(p.getNumJoints(self.id, physicsClientId=self.client))
        ]
        if tuple(names) != JOINTS:
            raise RuntimeError(f"unexpected joint order {names}")
        # Link index == index of the joint above it.
        link_of = {
            "torso": 2,
            "r_upper_leg": 3,
            "r_lower_leg": 4,
            "r_foot": 5,
            "l_upper_leg": 6,
            "l_lower_leg": 7,
            "l_foot": 8,
        }
        self.body_links = [link_of[name] for name in BODIES]
        self.foot_links = [link_of["r_foot"], link_of["l_foot"]]
        self.joint_ids = list(range(len(JOINTS)))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.p.disconnect(self.client)

    def reset(self, q, qd) -> None:
        """Set every joint position and velocity (9 each, in ``JOINTS`` order)."""
        for j in self.joint_ids:
            self.p.resetJointState(self.id, j, float(q[j]), float(qd[j]), physicsClientId=self.client)

    def joint_states(self):
        """Joint positions and velocities, two lists of 9 floats."""
        states = self.p.getJointStates(self.id, self.joint_ids, physicsClientId=self.client)
        return [s[0] for s in states], [s[1] for s in states]

    def feet(self, com, pitch, vel, omega) -> None:
        """Fill (2, 2), (2,), (2, 2), (2,) arrays with the feet's planar state (right, left)."""
        states = self.p.getLinkStates(
            self.id, self.foot_links, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=self.client
        )
        for f, s in enumerate(states):
            pos, quat, lin, ang = s[0], s[1], s[6], s[7]
            com[f, 0] = pos[0]
            com[f, 1] = pos[2]
            pitch[f] = 2.0 * math.atan2(quat[1], quat[3])
            vel[f, 0] = lin[0]
            vel[f, 1] = lin[2]
            omega[f] = ang[1]

    def bodies(self):
        """Planar state of the 7 bodies in ``BODIES`` order: COM (7, 2), pitch (7,), velocity (7, 2), omega (7,)."""
        states = self.p.getLinkStates(
            self.id, self.body_links, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=self.client
        )
        atan2 = math.atan2
        rows = np.array([(s[0][0], s[0][2], 2.0 * atan2(s[1][1], s[1][3]), s[6][0], s[6][2], s[7][1]) for s in states])
        return rows[:, 0:2], rows[:, 2], rows[:, 3:5], rows[:, 5]
