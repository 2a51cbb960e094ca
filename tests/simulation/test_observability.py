"""label_seen and the stance labels on real short walks, against a step-by-step account of the contacts."""

import math

import numpy as np

from walkbench.simulation import walking
from walkbench.simulation.biped import BODIES
from walkbench.simulation.config import SimConfig
from walkbench.simulation.contact import ContactModel
from walkbench.simulation.terrain import Terrain

FEET = (BODIES.index("r_foot"), BODIES.index("l_foot"))


def _short_segments(length: float = 0.5, n: int = 40) -> Terrain:
    """Segments shorter than a stride, each with its own slope and stiffness: many boundaries a walk."""
    slopes = np.radians(np.tile([0.0, 2.0, 0.0, -2.0], n // 4))
    return Terrain.from_segments(slopes, np.linspace(1500.0, 2500.0, n), length, -2.0)


def test_contact_notes_the_step_at_every_segment_a_vertex_is_below():
    terrain = Terrain.flat(2000.0, length=0.1, n_segments=10)  # segments start at -0.2 m
    sole = np.array([[-0.04, 0.0], [0.04, 0.0]])  # two vertices 8 cm apart, one segment each side
    model = ContactModel(terrain, sole, kd_ratio=0.1, mu=0.9, n_feet=1)
    still = (np.zeros(1), np.zeros((1, 2)), np.zeros(1))
    model.step(np.array([[0.05, 0.1]]), *still)  # in the air
    assert (model.touched == -1.0).all()
    model.step(np.array([[0.05, -0.001]]), *still)  # vertices at x 0.01 and 0.09: segments 2 and 2
    model.step(np.array([[0.12, -0.001]]), *still)  # x 0.08 and 0.16: segments 2 and 3
    assert model.touched.tolist() == [-1.0, -1.0, 3.0, 3.0] + [-1.0] * 6
    model.step(np.array([[0.12, 0.1]]), *still)  # lifted: the record stays
    assert model.touched[2:4].tolist() == [3.0, 3.0]


def _bookkeeping(hip_segment: int, hip_entry: int, touched: list[float]) -> np.ndarray:
    work = np.zeros(walking.TOUCHED + len(touched))
    work[walking.HIP_SEGMENT], work[walking.HIP_ENTRY] = hip_segment, hip_entry
    work[walking.TOUCHED :] = touched
    return work


def test_only_touches_since_the_hip_entered_count():
    # The hip entered segment 1 at step 50; segment 1 was last touched at step 40, segment 2 at 60.
    work = _bookkeeping(1, 50, [-1.0, 40.0, 60.0])
    assert not walking.seen_since_entry(work, 1, 67)  # touched before the hip came: not seen
    work[walking.TOUCHED + 1] = 50.0
    assert walking.seen_since_entry(work, 1, 67)  # touched at the step it came
    # The last step (67) took the hip on into segment 2: only a touch at step 67 counts there.
    assert not walking.seen_since_entry(work, 2, 67)
    work[walking.TOUCHED + 2] = 67.0
    assert walking.seen_since_entry(work, 2, 67)


def _walk_with_contact_log(monkeypatch, terrain: Terrain, seconds: float):
    """Simulate with ``physics_step`` wrapped: after each step, the hip's segment and the segments
    under touching sole vertices, found here in Python from the step's foot states."""
    log: list[tuple[int, set[int]]] = [(-1, set())]  # index = the physics step; step 0 took none
    original = walking.physics_step

    def logged(positions, velocities, constants, ground, vertex_state, touching, work):
        out = original(positions, velocities, constants, ground, vertex_state, touching, work)
        scratch = work[walking.SCRATCH : walking.FSM].reshape(8, 2)
        sole = constants[walking.SOLE :].reshape(-1, 2)
        touched = set()
        for f, v in zip(*np.nonzero(touching)):
            c, s = math.cos(scratch[walking.PITCH, f]), math.sin(scratch[walking.PITCH, f])
            px = scratch[walking.COM + f, 0] + (sole[v, 0] * c + sole[v, 1] * s)
            touched.add(int(terrain.segment(px)))
        log.append((int(terrain.segment(positions[0])), touched))
        return out

    monkeypatch.setattr(walking, "physics_step", logged)
    samples = []
    walk = walking.simulate(SimConfig(), terrain, seconds, on_sample=samples.append)
    return walk, samples, log


def _seen(log, segment: int, step: int) -> bool:
    """Whether a vertex touched ``segment`` at a step since the hip entered it (up to ``step``)."""
    entry = step
    while entry >= 1 and log[entry][0] == segment:
        entry -= 1
    entry = min(entry + 1, step)  # the hip crossed in the last step: entered at it
    return any(segment in log[s][1] for s in range(entry, step + 1))


def test_label_seen_follows_the_contacts_step_by_step(monkeypatch):
    terrain = _short_segments()
    walk, _, log = _walk_with_contact_log(monkeypatch, terrain, 8.0)
    assert not walk.fell
    steps = np.rint(walk.t / SimConfig().body.dt).astype(int)
    expected = np.array([_seen(log, s, k) for s, k in zip(walk.segment.tolist(), steps.tolist())])
    assert walk.label_seen.dtype == np.bool_
    assert (walk.label_seen == expected).all()
    unseen = ~walk.label_seen
    assert 0 < unseen.sum() < 0.2 * unseen.size  # some, but few: a foot is usually on the new segment
    # Unseen right after the hip crossed a boundary (not before it), until a foot gets there.
    assert (walk.boundary_dist[unseen] > 0).all()
    assert (walk.boundary_dist[unseen] < 0.15).all()
    # Within one stay of the hip on a segment, once seen it stays seen.
    stay = np.concatenate([[0], np.cumsum(np.diff(walk.segment) != 0)])
    for k in range(1, len(stay)):
        if stay[k] == stay[k - 1] and walk.label_seen[k - 1]:
            assert walk.label_seen[k]


def test_label_seen_on_one_segment_once_a_foot_is_down():
    terrain = Terrain.from_segments([0.0], [2000.0], 100.0, -50.0)
    walk = walking.simulate(SimConfig(), terrain, 3.0)
    assert walk.label_seen.all()  # the first sample comes after the feet, dropped from 1 mm, touch


def test_stance_labels_are_those_under_the_stance_foot_and_samples_match_the_walk():
    terrain = _short_segments()
    stance_x = []

    def record(t, biped, contact, controller):
        com = biped.bodies()[0]
        stance_x.append(com[FEET[0] if controller.fsm_state() <= 2 else FEET[1], 0])

    samples = []
    walk = walking.simulate(SimConfig(), terrain, 6.0, record=record, on_sample=samples.append)
    stance_segment = terrain.segment(np.array(stance_x))
    expected = np.stack([np.degrees(terrain.slope[stance_segment]), terrain.kp[stance_segment]], axis=1)
    assert walk.stance_labels.shape == (len(walk.t), 2)
    assert np.allclose(walk.stance_labels, expected, rtol=0, atol=1e-12)
    same = stance_segment == walk.segment
    assert 0 < same.sum() < same.size  # both cases occur on segments shorter than a stride
    assert (walk.stance_labels[same] == walk.labels[same]).all()
    assert (walk.stance_labels[~same] != walk.labels[~same]).any(axis=1).all()  # every segment differs

    assert len(samples) == len(walk.t)
    assert walking.Sample._fields[-3:] == ("label_seen", "slope_stance", "kp_stance")
    assert [s.label_seen for s in samples] == walk.label_seen.tolist()
    assert [(s.slope_stance, s.kp_stance) for s in samples] == [tuple(r) for r in walk.stance_labels.tolist()]
    assert [(s.slope, s.kp) for s in samples] == [tuple(r) for r in walk.labels.tolist()]
    assert [s.segment for s in samples] == walk.segment.tolist()


def test_the_bookkeeping_feeds_nothing_back_into_the_physics(monkeypatch):
    """A walk whose bookkeeping slots are poisoned (NaN) before every step is the same walk, bit for bit
    (the controller's target offsets between them are no bookkeeping: a belief moves them on purpose)."""
    terrain = _short_segments()
    original = walking.physics_step

    def poisoned(positions, velocities, constants, ground, vertex_state, touching, work):
        work[walking.STEPS : walking.OFFSETS] = np.nan
        work[walking.TOUCHED :] = np.nan
        return original(positions, velocities, constants, ground, vertex_state, touching, work)

    plain = walking.simulate(SimConfig(), terrain, 3.0)
    monkeypatch.setattr(walking, "physics_step", poisoned)
    other = walking.simulate(SimConfig(), terrain, 3.0)
    for name in ("features", "labels", "stance_labels", "hip_x", "fsm_state"):
        assert getattr(other, name).tobytes() == getattr(plain, name).tobytes(), name
    assert plain.label_seen.any() and not other.label_seen.any()  # the poison did reach the record
