"""The closed loop: walks on a ground under a controller, one row a walk.

A ``Ground`` is a terrain cell (the slope range and the stiffness range of its segments); a
``LoopPlan`` how many walks of how long, on which seed, and the belief's simulated lag. Walk k of
a ground is walked on ``walk_terrain(ground, seconds, seed, k)`` by the default simulator config
with that terrain, whatever the controller: the same walk blind, by the oracle and by each
estimator, so that their falls pair up walk by walk. Walks fan out over processes
(``walkbench.simulation.parallel.fan_out``); an estimator's streamer is loaded in the worker.

A row (``walk_row``): the ground, the controller, the estimator, its training and its suite cell
(empty for ``blind`` and ``oracle``), the seed and walk, whether and when it fell, distance, speed, whether it
stalled (``loop_metrics.stalled``), the clips of the belief, the belief's error σ against the truth
under the hip while it held one (slope deg, kp N/m), and the estimator's update latency p50/p99
(µs, on one thread in a worker; the walk's physics shares the core).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from walkbench.simulation.config import SimConfig, TerrainConfig
from walkbench.simulation.errors import ConfigError

from .beliefs import check_controller, controller_belief
from .loop_metrics import stalled, walk_speed

#: ``closed_loop.parquet``'s columns, one row a walk.
COLUMNS = [
    "terrain", "slope_max", "stiffness_lo", "stiffness_hi", "controller", "estimator", "training", "cell", "seed",
    "walk", "fell", "fall_time", "distance_m", "speed_mps", "stalled", "clips", "belief_sigma_slope", "belief_sigma_kp",
    "update_p50_us", "update_p99_us",
]  # fmt: skip


@dataclass(frozen=True)
class Ground:
    """A terrain cell: slopes drawn within ±``slope_max`` degrees, stiffness kp within ``stiffness`` N/m."""

    name: str
    slope_max: float
    stiffness: tuple[float, float] = (1000.0, 3000.0)

    def terrain(self) -> TerrainConfig:
        return TerrainConfig(
            slope_max=float(self.slope_max), stiffness=(float(self.stiffness[0]), float(self.stiffness[1]))
        )


@dataclass(frozen=True)
class LoopPlan:
    """How a ground is walked: ``walks`` walks of ``seconds`` s on ``seed``, the belief ``delay`` s late."""

    walks: int = 50
    seconds: float = 60.0
    seed: int = 2026  # no dataset walks on it: profiles and suites use seed 0 and tests small seeds
    delay: float = 0.0


@dataclass(frozen=True)
class Walker:
    """Who walks: a controller and, for ``estimated``, the run folder whose streamer is the belief,
    its mode and what the row calls its estimator, its training and (in a suite) its cell."""

    controller: str
    run_folder: str | None = None
    mode: str = "exact"
    estimator: str = ""
    training: str = ""
    cell: str = ""

    def check(self, plan: LoopPlan) -> None:
        check_controller(self.controller, plan.delay, has_run=self.run_folder is not None)
        if self.controller != "estimated" and self.run_folder is not None:
            raise ConfigError(f"controller {self.controller} walks without a run; {self.run_folder} given")


def sim_config(ground: Ground) -> SimConfig:
    """The simulator config every walk of ``ground`` takes: the default one on the ground's terrain."""
    return SimConfig(terrain=ground.terrain())


def walk_row(ground: Ground, walker: Walker, plan: LoopPlan, index: int) -> dict[str, Any]:
    """Walk ``index`` of ``ground`` by ``walker``; its row (``COLUMNS``). A module-level function, so
    that a worker process can run it."""
    from walkbench.simulation.terrain import walk_terrain
    from walkbench.simulation.walking import simulate

    from .online_model import load_streamer, simulator_features
    from .walk import LABEL_FIELDS, EstimateRecorder

    sim = sim_config(ground)
    streamer = None
    if walker.run_folder is not None:
        streamer = load_streamer(walker.run_folder, walker.mode, raw_features=simulator_features(sim))
        streamer.reset()
    targets = streamer.targets if streamer is not None else ("slope", "compliance")
    recorder = EstimateRecorder(streamer, LABEL_FIELDS["hip"], targets, time_updates=True)
    belief = controller_belief(walker.controller, estimates=recorder, delay_s=plan.delay, rate_hz=sim.sensors.rate_hz)
    terrain = walk_terrain(sim.terrain, plan.seconds, plan.seed, index)
    walk = simulate(sim, terrain, plan.seconds, on_sample=recorder, belief=belief)
    return {
        "terrain": ground.name,
        "slope_max": float(ground.slope_max),
        "stiffness_lo": float(ground.stiffness[0]),
        "stiffness_hi": float(ground.stiffness[1]),
        "controller": walker.controller,
        "estimator": walker.estimator,
        "training": walker.training,
        "cell": walker.cell,
        "seed": int(plan.seed),
        "walk": int(index),
        "fell": bool(walk.fell),
        "fall_time": float(walk.fall_time) if walk.fall_time is not None else math.nan,
        "distance_m": float(walk.distance),
        "speed_mps": walk_speed(walk),
        "stalled": stalled(walk.t, walk.hip_x, walk.fell),
        "clips": int(walk.clips),
        **_belief_sigmas(walk, recorder),
        **_latencies(recorder.update_us),
    }


def _belief_sigmas(walk: Any, recorder: Any) -> dict[str, float]:
    """The σ of the belief's error against the truth under the hip, over the samples it held one."""
    if walk.belief is None:
        return {"belief_sigma_slope": math.nan, "belief_sigma_kp": math.nan}
    n = len(recorder.rows["t"])
    truth_slope = np.asarray(recorder.rows.get("slope", [math.nan] * n), np.float64)
    truth_kp = np.asarray(recorder.rows.get("compliance", [math.nan] * n), np.float64)
    out = {}
    for k, (name, values) in enumerate((("slope", truth_slope), ("kp", truth_kp))):
        error = np.asarray(walk.belief, np.float64)[:n, k] - values
        error = error[np.isfinite(error)]
        out[f"belief_sigma_{name}"] = float(error.std()) if error.size else math.nan
    return out


def _latencies(update_us: list[float]) -> dict[str, float]:
    if not update_us:
        return {"update_p50_us": math.nan, "update_p99_us": math.nan}
    values = np.asarray(update_us, np.float64)
    return {"update_p50_us": float(np.percentile(values, 50)), "update_p99_us": float(np.percentile(values, 99))}


def walk_ground(ground: Ground, walker: Walker, plan: LoopPlan, *, jobs: int = 1, on_row=None) -> list[dict[str, Any]]:
    """Every walk of ``ground`` by ``walker`` (``plan.walks`` of them, over ``jobs`` processes), in
    walk order; ``on_row(row)`` is called as each arrives."""
    from walkbench.simulation.parallel import fan_out

    walker.check(plan)
    rows = []
    for row in fan_out(walk_row, [(ground, walker, plan, k) for k in range(plan.walks)], jobs=max(1, jobs)):
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return sorted(rows, key=lambda r: r["walk"])
