"""The contact model against hand-computed cases (section 3.2)."""

import math

import numpy as np
import pytest

from walkbench.simulation.biped import foot_urdf, import_pybullet, load_model
from walkbench.simulation.config import BodyConfig, TerrainConfig
from walkbench.simulation.contact import ContactModel, contact_forces, ground_rows, sole_vertices
from walkbench.simulation.terrain import Terrain

BODY = BodyConfig()
SOLE = sole_vertices(BODY.foot_length, BODY.heel_behind_ankle, BODY.foot_height, BODY.n_sole_vertices)


def _settle_foot(mass: float, kp: float, seconds: float = 1.5) -> float:
    """Rest a lone flat foot on level ground of stiffness kp; return how far its sole sank (m)."""
    p = import_pybullet()
    client = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -BODY.gravity, physicsClientId=client)
        p.setTimeStep(BODY.dt, physicsClientId=client)
        foot = load_model(p, client, foot_urdf(BODY, mass))
        half = BODY.foot_height / 2
        p.resetJointState(foot, 1, half + 0.002, 0.0, physicsClientId=client)
        model = ContactModel(Terrain.flat(kp), SOLE, kd_ratio=0.1, mu=0.9, n_feet=1)
        com, pitch, vel, omega = np.zeros((1, 2)), np.zeros(1), np.zeros((1, 2)), np.zeros(1)
        for _ in range(int(seconds / BODY.dt)):
            states = p.getJointStates(foot, [0, 1, 2], physicsClientId=client)
            com[0] = states[0][0], states[1][0]
            pitch[0] = states[2][0]
            vel[0] = states[0][1], states[1][1]
            omega[0] = states[2][1]
            totals = model.step(com, pitch, vel, omega)
            p.applyExternalForce(
                foot,
                2,
                (totals[0, 0], 0, totals[0, 1]),
                (com[0, 0], 0, com[0, 1]),
                p.WORLD_FRAME,
                physicsClientId=client,
            )
            p.applyExternalTorque(foot, 2, (0, totals[0, 2], 0), p.WORLD_FRAME, physicsClientId=client)
            p.stepSimulation(physicsClientId=client)
        z = p.getJointState(foot, 1, physicsClientId=client)[0]
        assert model.touching.all(), "a flat resting foot touches with every vertex"
        return -(z - half)
    finally:
        p.disconnect(client)


# A lone 1 kg foot on kp 3000 is past the explicit-damping limit dt * n * kd / m < 2 (3.3 here) and
# chatters; on the walker the leg above it adds mass. So the stiff case carries a 5 kg load.
@pytest.mark.parametrize("mass, kp", [(1.0, 1000.0), (5.0, 3000.0), (45.0, 2000.0)])
def test_resting_foot_sinks_by_weight_over_n_k(mass, kp):
    sinkage = _settle_foot(mass, kp)
    expected = mass * BODY.gravity / (BODY.n_sole_vertices * kp)
    assert sinkage == pytest.approx(expected, rel=0.05)


def _random_feet(rng, n_feet=2):
    com = np.column_stack([rng.uniform(-1, 1, n_feet), rng.uniform(-0.03, 0.03, n_feet)])
    return (com, rng.uniform(-0.6, 0.6, n_feet), rng.normal(0, 1.5, (n_feet, 2)), rng.normal(0, 6, n_feet))


def test_no_vertex_pulls_and_friction_stays_in_the_cone():
    rng = np.random.default_rng(3)
    terrain = Terrain.generate(TerrainConfig(), 20.0, rng)
    mu = 0.6
    model = ContactModel(terrain, SOLE, kd_ratio=0.1, mu=mu)
    checked = 0
    for _ in range(3000):
        totals = model.step(*_random_feet(rng))
        for f in range(2):
            for v in np.flatnonzero(model.touching[f]):
                x = model.anchor[f, v, 0]
                theta = terrain.slope[terrain.segment(x)]
                normal = np.array([-math.sin(theta), math.cos(theta)])
                tangent = np.array([math.cos(theta), math.sin(theta)])
                force = model.vertex_force[f, v]
                f_n, f_t = force @ normal, force @ tangent
                assert f_n >= -1e-9, "a vertex force pulls the foot into the ground"
                assert abs(f_t) <= mu * f_n + 1e-9, "a tangential force outside the friction cone"
                checked += 1
        assert np.allclose(totals[:, :2], model.vertex_force.sum(axis=1))
    assert checked > 1000


def test_anchor_is_forgotten_when_the_vertex_leaves_the_ground():
    model = ContactModel(Terrain.flat(2000.0), SOLE, kd_ratio=0.1, mu=0.9, n_feet=1)
    still = (np.zeros((1, 2)), np.zeros(1), np.zeros((1, 2)), np.zeros(1))
    com = np.array([[0.0, -0.01]])
    model.step(com, *still[1:])
    assert model.touching.all()
    model.step(np.array([[0.3, 0.2]]), *still[1:])
    assert not model.touching.any()
    assert not model.vertex_force.any()
    model.step(np.array([[0.3, -0.01]]), *still[1:])
    # A new first contact: anchors are the new points, so the horizontal force is zero at rest.
    assert np.allclose(model.vertex_force[0, :, 0], 0.0)


def test_sliding_vertex_is_resisted_and_its_anchor_trails():
    """A vertex dragged forward feels friction mu*Fn backwards, with Cp behind it."""
    sole = np.zeros((1, 2))
    terrain = Terrain.flat(2000.0)
    anchor, touching = np.zeros((1, 1, 2)), np.zeros((1, 1), dtype=np.bool_)
    force, totals = np.zeros((1, 1, 2)), np.zeros((1, 4))
    for k in range(20):
        com = np.array([[0.0005 * k, -0.01]])
        contact_forces(
            com,
            np.zeros(1),
            np.array([[1.0, 0.0]]),
            np.zeros(1),
            sole,
            anchor,
            touching,
            ground_rows(terrain),
            terrain.length,
            0.1,
            0.5,
            force,
            totals,
            np.full(terrain.x0.size, -1.0),
            float(k),
        )
    assert force[0, 0, 1] == pytest.approx(2000.0 * 0.01)  # kp * depth
    assert force[0, 0, 0] == pytest.approx(-0.5 * force[0, 0, 1])
    assert anchor[0, 0, 0] < com[0, 0]
