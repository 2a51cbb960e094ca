"""The walker's sensor stream (section 4.3.1): the feature schema and the 30 Hz sample.

45 features a sample. ``state`` (23): the torso's linear velocity (x, vertical), then for each of
the 7 bodies its distance to the root (the hip joint), its orientation and its angular velocity.
``forces`` (22, 11 a foot): each sole's 22 vertices give 44 world-frame components laid out vertex
by vertex (fx0, fz0, fx1, fz1, ...), each averaged over the physics steps since the previous
sample, then averaged in consecutive blocks of 4 (as in the thesis author's code).
"""

from __future__ import annotations

import numpy as np

from .biped import BODIES
from .vocabulary import META_COLUMNS, label_schema

LABELS = tuple(label_schema())
META = META_COLUMNS


def feature_schema(n_vertices: int = 22, block: int = 4) -> list[dict]:
    """Every feature column with its group and unit, in sample order."""
    schema = [
        {"name": "torso_vx", "group": "state", "unit": "m/s"},
        {"name": "torso_vz", "group": "state", "unit": "m/s"},
    ]
    for body in BODIES:
        schema += [
            {"name": f"{body}_dist", "group": "state", "unit": "m"},
            {"name": f"{body}_angle", "group": "state", "unit": "rad"},
            {"name": f"{body}_angvel", "group": "state", "unit": "rad/s"},
        ]
    components = 2 * n_vertices
    if components % block:
        raise ValueError(f"{components} force components do not split into blocks of {block}")
    for foot in ("r_foot", "l_foot"):
        schema += [{"name": f"{foot}_force{k}", "group": "forces", "unit": "N"} for k in range(components // block)]
    return schema


def state_features(hip_xz, torso_velocity, com, pitch, omega) -> np.ndarray:
    """The 23 state values from the hip (2,), torso velocity (2,) and body COM (7, 2), pitch (7,), omega (7,)."""
    dist = np.hypot(com[:, 0] - hip_xz[0], com[:, 1] - hip_xz[1])
    per_body = np.stack([dist, pitch, omega], axis=1).ravel()
    return np.concatenate([torso_velocity, per_body])


def force_features(force_sum: np.ndarray, n_steps: int, block: int) -> np.ndarray:
    """The 22 force values from per-vertex forces (feet, V, 2) summed over ``n_steps`` steps."""
    mean = force_sum / max(n_steps, 1)  # (feet, V, 2): average over the steps since the last sample
    per_foot = mean.reshape(mean.shape[0], -1)  # fx0, fz0, fx1, fz1, ...
    return per_foot.reshape(per_foot.shape[0], -1, block).mean(axis=2).ravel()
