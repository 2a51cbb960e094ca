"""``bench walk``: a new walk in the simulator with a run's saved estimator in the loop.

The walker walks new ground (``walkbench.simulation.terrain.walk_terrain``) under the config of the run's
dataset, with optional overrides; at each 30 Hz sample ``simulate`` hands the sample to
``on_sample``, which steps the run's streamer (``online_model.load_streamer``), so the estimate of
a sample exists before the walk goes on, as it would for a controller. The estimator only reads the
samples: the walk is the same with it and without it. ``record`` keeps the poses and foot forces for
the drawing (``walkbench.report.walk_figure``); the harness itself draws nothing.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from walkbench.simulation import outputs
from walkbench.simulation.config import DatasetConfig, from_dict
from walkbench.simulation.dataset import MAX_EPISODES, validate_config, verify
from walkbench.simulation.errors import ConfigError, WalkbenchError
from walkbench.simulation.replace import new_file

from .online_model import OnlineStreamer, load_streamer, simulator_features
from .run_folder import read_document

#: What a walk folder holds: the estimates, the GIF and, where ffmpeg is installed, an MP4.
WALK = outputs.WALK
#: The index of a new walk's ground: datasets number their walks from 0 to at most
#: ``MAX_EPISODES - 1``, so the ground is never one of a dataset's walks.
NEW_WALK = MAX_EPISODES
#: Longest walk ``bench walk`` simulates (s): its poses and frames are held in memory, ~11 MB a second.
MAX_WALK_SECONDS = 300.0
#: Which ``Sample`` field holds each target's label, by label source (``hip`` is the thesis's).
LABEL_FIELDS = {
    "hip": {"slope": "slope", "compliance": "kp"},
    "stance": {"slope": "slope_stance", "compliance": "kp_stance"},
}


@dataclass(frozen=True)
class WalkSpec:
    """One ``bench walk``: the flags, one a field."""

    mode: str = "exact"  # the streamer's mode: exact, or one of the estimator's stream_modes
    seconds: float = 20.0  # simulated seconds
    seed: int = 0  # the seed of the new walk's ground
    slope_max: float | None = None  # largest slope magnitude in degrees (default: the dataset's)
    stiffness: tuple[float, float] | None = None  # stiffness range kp in N/m (default: the dataset's)
    out: str | None = None  # the walk folder (default: a new walk-seedK-MODE-N folder in the run folder)


@dataclass
class InLoopWalk:
    """A walk with its estimates: the table written, the poses for drawing and the timings."""

    folder: Path
    estimates: Any  # pandas DataFrame: one row a sample, physical units (see ``estimates_frame``)
    frames: list[dict]  # a pose a sample: t, points (``simulation.biped.skeleton``), forces (2, V, 2) N, state
    terrain: Any  # walkbench.simulation.terrain.Terrain
    walk: Any  # walkbench.simulation.walking.Walk
    estimator: str  # the run's estimator name
    seed: int  # the seed of the ground
    targets: tuple[str, ...]
    units: tuple[str, ...]
    mode: str
    config_source: str  # where the SimConfig came from
    loop_seconds: float  # wall seconds of the simulate call, less the pose recording for the drawing
    estimator_seconds: float  # wall seconds inside the streamer's update
    samples: int  # samples the walk produced (estimated)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second of the loop, estimator included."""
        return float(self.walk.sim_seconds / self.loop_seconds) if self.loop_seconds > 0 else float("inf")

    @property
    def estimator_share(self) -> float:
        """The estimator's share of the loop's wall time (0..1)."""
        return self.estimator_seconds / self.loop_seconds if self.loop_seconds > 0 else 0.0


def walk_config(document: dict, spec: WalkSpec) -> tuple[DatasetConfig, str]:
    """The walk's config (validated) and where it came from: the run's dataset manifest, else the default."""
    folder = document.get("spec", {}).get("dataset")
    base, source = DatasetConfig(), "the default config"
    if isinstance(folder, str) and folder and Path(folder).is_dir():
        # Checked, not trusted: an edited manifest (a slope range, dt) is refused, never walked on.
        try:
            manifest = verify(folder)
            base = from_dict(DatasetConfig, manifest["config"])
            validate_config(base)
        except (WalkbenchError, KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                f"the run's dataset {folder} fails its check ({str(exc).splitlines()[0][:160]}); "
                "repair or remove it (the walk would then take the default config)"
            ) from None
        source = f"the config of {folder}"
    elif isinstance(folder, str) and folder:
        source = f"the default config ({folder} is gone)"
    terrain = base.sim.terrain
    if spec.slope_max is not None:
        terrain = dataclasses.replace(terrain, slope_max=spec.slope_max)
    if spec.stiffness is not None:
        lo, hi = spec.stiffness
        terrain = dataclasses.replace(terrain, stiffness=(float(lo), float(hi)))
    config = dataclasses.replace(
        base, seconds=spec.seconds, seed=spec.seed, sim=dataclasses.replace(base.sim, terrain=terrain)
    )
    validate_config(config)
    if config.seconds > MAX_WALK_SECONDS:
        raise ConfigError(
            f"seconds must be at most {MAX_WALK_SECONDS:g} for bench walk, got {config.seconds:g}: it keeps every "
            "pose and GIF frame in memory (about 11 MB a simulated second)"
        )
    return config, source


def default_out(run_folder: Path, spec: WalkSpec) -> Path:
    """The first ``walk-seedK-MODE-N`` folder of the run folder that does not exist yet."""
    n = 1
    while os.path.lexists(run_folder / f"walk-seed{spec.seed}-{spec.mode}-{n}"):
        n += 1
    return run_folder / f"walk-seed{spec.seed}-{spec.mode}-{n}"


def reserve_default_out(run_folder: Path, spec: WalkSpec) -> Path:
    """``default_out``, made now (an empty folder): two walks started at once never share one."""
    while True:
        out = default_out(run_folder, spec)
        try:
            out.mkdir()
        except FileExistsError:
            continue  # another walk took it a moment ago
        return out


def prepare(run_folder: str | os.PathLike, spec: WalkSpec) -> tuple[dict, DatasetConfig, str, OnlineStreamer, Path]:
    """Every check before the walk: the run, the config with its overrides, the mode, the output folder."""
    run_folder = Path(run_folder)
    document = read_document(run_folder)
    config, source = walk_config(document, spec)
    streamer = load_streamer(run_folder, spec.mode, raw_features=simulator_features(config.sim))
    if spec.out is not None:
        out = outputs.claim(Path(spec.out), WALK, "--out")
    else:
        outputs.check_location(run_folder, "the run folder")
        out = reserve_default_out(run_folder, spec)  # the last check: nothing else can refuse the walk now
    return document, config, source, streamer, out


def estimates_frame(rows: dict[str, list], targets: tuple[str, ...], with_sigma: bool):
    """The ``estimates.parquet`` table: t, hip_x, each target's truth, then each ``_est``, then each
    ``_sigma`` (the predictive σ, where the estimator has one)."""
    import pandas as pd

    columns: dict[str, np.ndarray] = {"t": np.asarray(rows["t"]), "hip_x": np.asarray(rows["hip_x"])}
    suffixes = ("", "_est", "_sigma") if with_sigma else ("", "_est")
    for suffix in suffixes:
        for target in targets:
            columns[f"{target}{suffix}"] = np.asarray(rows[f"{target}{suffix}"], np.float64)
    return pd.DataFrame(columns)


class _EstimateRecorder:
    """The ``on_sample`` callback of a walk with the estimator in the loop: each sample goes to the
    streamer, and its time, hip position, truths (by ``fields``, the run's label source) and
    estimates are kept in ``rows``; ``seconds`` counts the time spent in the streamer."""

    def __init__(self, streamer: Any, fields: dict[str, str]):
        self.streamer = streamer
        self.fields = fields
        self.rows: dict[str, list] = {"t": [], "hip_x": []}
        for target in streamer.targets:
            self.rows.update({target: [], f"{target}_est": [], f"{target}_sigma": []})
        self.seconds = 0.0
        # Whether the estimator has a sigma: known from its last estimate (an exact streamer answers
        # NaN sigmas until its window fills, before it has asked the estimator).
        self.with_sigma = False

    def __call__(self, sample: Any) -> None:
        start = time.perf_counter()
        estimate = self.streamer.update(sample.features)
        self.seconds += time.perf_counter() - start
        rows = self.rows
        rows["t"].append(sample.t)
        rows["hip_x"].append(sample.hip_x)
        for k, target in enumerate(self.streamer.targets):
            rows[target].append(getattr(sample, self.fields.get(target, target), np.nan))
            rows[f"{target}_est"].append(estimate.mean[k])
            rows[f"{target}_sigma"].append(np.nan if estimate.sigma is None else estimate.sigma[k])
        self.with_sigma = estimate.sigma is not None


def walk(run_folder: str | os.PathLike, spec: WalkSpec) -> InLoopWalk:
    """Check everything, then walk ``spec.seconds`` with the estimator in the loop and write
    ``estimates.parquet`` into the walk folder (the caller draws ``walk.gif`` from the result)."""
    from walkbench.simulation.frames import FrameRecorder
    from walkbench.simulation.terrain import walk_terrain
    from walkbench.simulation.walking import simulate

    document, config, source, streamer, out = prepare(run_folder, spec)
    terrain = walk_terrain(config.sim.terrain, config.seconds, config.seed, NEW_WALK)
    record = FrameRecorder(config.sim.body)
    estimates = _EstimateRecorder(streamer, LABEL_FIELDS[str(document["spec"].get("label", "hip"))])
    streamer.reset()
    start = time.perf_counter()
    result = simulate(config.sim, terrain, config.seconds, record=record, on_sample=estimates)
    loop_seconds = time.perf_counter() - start - record.seconds
    frame = estimates_frame(estimates.rows, streamer.targets, estimates.with_sigma)
    out = outputs.start(out, WALK, "--out" if spec.out is not None else "the walk folder")
    with new_file(out / "estimates.parquet") as temporary:
        frame.to_parquet(temporary, index=False)
    outputs.record(out, WALK, "estimates.parquet")
    return InLoopWalk(
        folder=out,
        estimates=frame,
        frames=record.frames,
        terrain=terrain,
        walk=result,
        estimator=str(document["estimator"]["name"]),
        seed=config.seed,
        targets=streamer.targets,
        units=streamer.units,
        mode=streamer.mode,
        config_source=source,
        loop_seconds=loop_seconds,
        estimator_seconds=estimates.seconds,
        samples=len(frame),
    )
