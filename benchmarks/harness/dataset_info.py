"""A dataset's physical constants, read once from its manifest into the typed ``DatasetInfo``.

The manifest records how its walks were made twice over: the ``physics`` block (rate, sole
vertices, contact damping, as the simulator ran) and the whole ``config`` (body, terrain, sensors).
``physics`` is read first; what it lacks comes from the config, and what the config lacks (a
manifest written before a key existed) from the simulator's own defaults, ``walkbench.simulation.config``:
the one place those numbers live.
"""

from __future__ import annotations

from typing import Any

from walkbench.estimators.dataset_info import DatasetInfo
from walkbench.simulation.config import SimConfig, from_dict


def dataset_info(manifest: dict[str, Any]) -> DatasetInfo:
    """The ``DatasetInfo`` of a manifest: physics block first, then the config, then the defaults."""
    physics = manifest.get("physics", {})
    sim = from_dict(SimConfig, manifest.get("config", {}).get("sim", {}))
    body, terrain = sim.body, sim.terrain
    low, high = terrain.stiffness
    return DatasetInfo(
        rate_hz=float(physics.get("rate_hz", sim.sensors.rate_hz)),
        kd_ratio=float(physics.get("kd_ratio", sim.contact.kd_ratio)),
        sole_vertices=int(physics.get("sole_vertices", body.n_sole_vertices)),
        torso_length=float(body.torso_length),
        upper_leg_length=float(body.upper_leg_length),
        lower_leg_length=float(body.lower_leg_length),
        foot_length=float(body.foot_length),
        foot_height=float(body.foot_height),
        heel_behind_ankle=float(body.heel_behind_ankle),
        segment_length=float(terrain.segment_length),
        slope_max=float(terrain.slope_max),
        stiffness=(float(low), float(high)),
    )
