"""``bench walk``: a new walk in the simulator, its controller blind, adapted to the truth, or fed by
a run's estimator.

The walker walks new ground (``walkbench.simulation.terrain.walk_terrain``) under the config of the
run's dataset (or, with no run, the paper profile's), with optional overrides. At each 30 Hz sample
``simulate`` hands the sample to ``on_sample``, which steps the run's streamer
(``online_model.load_streamer``) and keeps its estimate; then asks the controller's belief source
(``beliefs.controller_belief``), whose answer moves the gait's targets for the steps after that
sample. With ``--controller blind`` (the default) the estimator only reads: the walk is the same
with it and without it. ``record`` keeps the poses and foot forces for the drawing
(``walkbench.report.walk_figure``); the harness itself draws nothing.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from walkbench.simulation import jsonio, outputs
from walkbench.simulation.config import DatasetConfig, from_dict
from walkbench.simulation.dataset import MAX_EPISODES, make_config, validate_config, verify
from walkbench.simulation.errors import ConfigError, WalkbenchError
from walkbench.simulation.replace import new_file

from .beliefs import BLIND_BELIEF, check_controller, controller_belief
from .loop_metrics import walk_speed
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
#: The targets a walk with no run shows (the truth and the controller's belief), with their units.
ALL_TARGETS = (("slope", "deg"), ("compliance", "N/m"))


@dataclass(frozen=True)
class WalkSpec:
    """One ``bench walk``: the flags, one a field."""

    mode: str = "exact"  # the streamer's mode: exact, or one of the estimator's stream_modes
    controller: str = "blind"  # blind, oracle or estimated (the run's streamer is the belief)
    delay: float = 0.0  # s of simulated lag added to the controller's belief
    seconds: float = 20.0  # simulated seconds
    seed: int = 0  # the seed of the new walk's ground
    slope_max: float | None = None  # largest slope magnitude in degrees (default: the dataset's)
    stiffness: tuple[float, float] | None = None  # stiffness range kp in N/m (default: the dataset's)
    out: str | None = None  # the walk folder (default: a new walk-seedK-... folder, see ``default_out``)


@dataclass
class InLoopWalk:
    """A walk with its estimates: the table written, the poses for drawing and the timings."""

    folder: Path
    estimates: Any  # pandas DataFrame: one row a sample, physical units (see ``estimates_frame``)
    frames: list[dict]  # a pose a sample: t, points (``simulation.biped.skeleton``), forces (2, V, 2) N, state
    terrain: Any  # walkbench.simulation.terrain.Terrain
    walk: Any  # walkbench.simulation.walking.Walk
    estimator: str | None  # the run's estimator name (None: a walk with no run)
    seed: int  # the seed of the ground
    targets: tuple[str, ...]
    units: tuple[str, ...]
    mode: str | None  # the streamer's mode (None: no run)
    controller: str
    config_source: str  # where the SimConfig came from
    summary: dict[str, Any]  # ``walk.json``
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


def walk_config(document: dict | None, spec: WalkSpec) -> tuple[DatasetConfig, str]:
    """The walk's config (validated) and where it came from: the run's dataset manifest, else the
    default; with no run (``document`` None), the paper profile's."""
    base, source = _base_config(document)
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


def _base_config(document: dict | None) -> tuple[DatasetConfig, str]:
    if document is None:
        return make_config("paper"), "the paper profile's config"
    folder = document.get("spec", {}).get("dataset")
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
        return base, f"the config of {folder}"
    if isinstance(folder, str) and folder:
        return DatasetConfig(), f"the default config ({folder} is gone)"
    return DatasetConfig(), "the default config"


def default_out(parent: Path, spec: WalkSpec, *, with_run: bool = True) -> Path:
    """The first walk folder of ``parent`` that does not exist yet: ``walk-seedK-MODE-N`` in a run
    folder (``walk-seedK-MODE-CONTROLLER-N`` when the estimate drives the walker or the oracle
    does), ``walk-seedK-CONTROLLER-N`` for a walk with no run."""
    if with_run:
        stem = f"walk-seed{spec.seed}-{spec.mode}" + ("" if spec.controller == "blind" else f"-{spec.controller}")
    else:
        stem = f"walk-seed{spec.seed}-{spec.controller}"
    n = 1
    while os.path.lexists(parent / f"{stem}-{n}"):
        n += 1
    return parent / f"{stem}-{n}"


def reserve_default_out(parent: Path, spec: WalkSpec, *, with_run: bool = True) -> Path:
    """``default_out``, made now (an empty folder): two walks started at once never share one."""
    while True:
        out = default_out(parent, spec, with_run=with_run)
        try:
            out.mkdir()
        except FileExistsError:
            continue  # another walk took it a moment ago
        return out


@dataclass(frozen=True)
class Prepared:
    """Everything a walk needs, checked: the run's document and streamer (None: no run), the config."""

    document: dict | None
    config: DatasetConfig
    source: str
    streamer: OnlineStreamer | None
    out: Path


def prepare(run_folder: str | os.PathLike | None, spec: WalkSpec) -> Prepared:
    """Every check before the walk: the controller, the run, the config with its overrides, the
    mode, the output folder."""
    check_controller(spec.controller, spec.delay, has_run=run_folder is not None)
    if run_folder is None and spec.mode != WalkSpec.mode:
        raise ConfigError(f"--mode {spec.mode!s:.40} streams a run's estimator: give the run folder (bench walk RUN)")
    document = streamer = None
    if run_folder is not None:
        run_folder = Path(run_folder)
        document = read_document(run_folder)
    config, source = walk_config(document, spec)
    if run_folder is not None:
        streamer = load_streamer(run_folder, spec.mode, raw_features=simulator_features(config.sim))
    if spec.out is not None:
        out = outputs.claim(Path(spec.out), WALK, "--out")
    else:
        parent = Path(run_folder) if run_folder is not None else Path.cwd()
        outputs.check_location(parent, "the run folder" if run_folder is not None else "the current folder")
        out = reserve_default_out(parent, spec, with_run=run_folder is not None)  # the last check
    return Prepared(document, config, source, streamer, out)


def estimates_frame(rows: dict[str, list], targets: tuple[str, ...], suffixes: tuple[str, ...]):
    """The ``estimates.parquet`` table: t, hip_x, then for each suffix (``""`` the truth, ``_est``,
    ``_sigma`` the predictive σ, ``_belief`` the controller's) each target's column, then
    ``controller`` and, with estimates, ``sensor_flags`` (the sensor groups flagged at each sample,
    comma-separated; "" none)."""
    import pandas as pd

    columns: dict[str, Any] = {"t": np.asarray(rows["t"]), "hip_x": np.asarray(rows["hip_x"])}
    for suffix in suffixes:
        for target in targets:
            columns[f"{target}{suffix}"] = np.asarray(rows[f"{target}{suffix}"], np.float64)
    columns["controller"] = rows["controller"]
    if "_est" in suffixes and len(rows.get("sensor_flags", ())) == len(columns["t"]):
        columns["sensor_flags"] = rows["sensor_flags"]
    return pd.DataFrame(columns)


class EstimateRecorder:
    """The ``on_sample`` callback of a walk: each sample goes to the streamer (where there is a
    run), and its time, hip position, truths (by ``fields``, the run's label source) and estimates
    are kept in ``rows``; ``seconds`` counts the time spent in the streamer (and ``update_us`` each
    update's, with ``time_updates``). ``answer()`` is the last estimate as a controller's belief."""

    def __init__(self, streamer: Any, fields: dict[str, str], targets: tuple[str, ...], *, time_updates: bool = False):
        self.streamer = streamer
        self.fields = fields
        self.targets = targets
        self.rows: dict[str, list] = {"t": [], "hip_x": []}
        for target in targets:
            self.rows.update({target: [], f"{target}_est": [], f"{target}_sigma": []})
        self.rows["sensor_flags"] = []
        self.seconds = 0.0
        self.update_us: list[float] = []  # each update's wall time (µs), when ``time_updates``
        self.time_updates = time_updates
        # Whether the estimator has a sigma: known from its last estimate (an exact streamer answers
        # NaN sigmas until its window fills, before it has asked the estimator).
        self.with_sigma = False
        self.last = np.full(len(targets), np.nan)
        self.flags: tuple[str, ...] = ()  # the sensor groups the last estimate's stream flagged
        self.flagged_samples = 0  # samples whose estimate came from a flagged stream

    def __call__(self, sample: Any) -> None:
        rows = self.rows
        rows["t"].append(sample.t)
        rows["hip_x"].append(sample.hip_x)
        for target in self.targets:
            rows[target].append(getattr(sample, self.fields.get(target, target), np.nan))
        if self.streamer is None:
            rows["sensor_flags"].append("")
            return
        start = time.perf_counter()
        estimate = self.streamer.update(sample.features)
        took = time.perf_counter() - start
        self.seconds += took
        if self.time_updates:
            self.update_us.append(took * 1e6)
        self.last = estimate.mean
        self.flags = tuple(getattr(estimate, "flags", ()))
        self.flagged_samples += bool(self.flags)
        rows["sensor_flags"].append(",".join(self.flags))
        for k, target in enumerate(self.targets):
            rows[f"{target}_est"].append(estimate.mean[k])
            rows[f"{target}_sigma"].append(np.nan if estimate.sigma is None else estimate.sigma[k])
        self.with_sigma = estimate.sigma is not None

    def answer(self) -> tuple[float, float]:
        """The last estimate as a belief: (slope deg, kp N/m), NaN for a target the run lacks; from a
        stream whose sensors are flagged, ``BLIND_BELIEF`` (the blind walker's flat, stiff ground)."""
        if self.flags:
            return BLIND_BELIEF
        by_target = dict(zip(self.targets, (float(v) for v in self.last)))
        return (by_target.get("slope", np.nan), by_target.get("compliance", np.nan))


def walk(run_folder: str | os.PathLike | None, spec: WalkSpec) -> InLoopWalk:
    """Check everything, then walk ``spec.seconds`` under ``spec.controller`` and write
    ``estimates.parquet`` and ``walk.json`` into the walk folder (the caller draws ``walk.gif``)."""
    from walkbench.simulation.frames import FrameRecorder
    from walkbench.simulation.terrain import walk_terrain
    from walkbench.simulation.walking import simulate

    ready = prepare(run_folder, spec)
    config, streamer = ready.config, ready.streamer
    terrain = walk_terrain(config.sim.terrain, config.seconds, config.seed, NEW_WALK)
    record = FrameRecorder(config.sim.body)
    targets, units = (streamer.targets, streamer.units) if streamer else tuple(zip(*ALL_TARGETS))
    label_source = str(ready.document["spec"].get("label", "hip")) if ready.document else "hip"
    estimates = EstimateRecorder(streamer, LABEL_FIELDS[label_source], targets)
    belief = controller_belief(
        spec.controller, estimates=estimates, delay_s=spec.delay, rate_hz=config.sim.sensors.rate_hz
    )
    if streamer is not None:
        streamer.reset()
    start = time.perf_counter()
    result = simulate(config.sim, terrain, config.seconds, record=record, on_sample=estimates, belief=belief)
    loop_seconds = time.perf_counter() - start - record.seconds
    frame = _frame(estimates, result, spec.controller)
    summary = walk_summary(result, config, spec, ready.document)
    out = outputs.start(ready.out, WALK, "--out" if spec.out is not None else "the walk folder")
    with new_file(out / "estimates.parquet") as temporary:
        frame.to_parquet(temporary, index=False)
    jsonio.write(out / "walk.json", summary)
    outputs.record(out, WALK, "estimates.parquet", "walk.json")
    return InLoopWalk(
        folder=out,
        estimates=frame,
        frames=record.frames,
        terrain=terrain,
        walk=result,
        estimator=str(ready.document["estimator"]["name"]) if ready.document else None,
        seed=config.seed,
        targets=tuple(targets),
        units=tuple(units),
        mode=streamer.mode if streamer else None,
        controller=spec.controller,
        config_source=ready.source,
        summary=summary,
        loop_seconds=loop_seconds,
        estimator_seconds=estimates.seconds,
        samples=len(frame),
    )


def _frame(estimates: EstimateRecorder, result: Any, controller: str):
    """The estimates table of a finished walk, with the belief the controller walked by after each sample."""
    rows, n = estimates.rows, len(estimates.rows["t"])
    suffixes: tuple[str, ...] = ("",)
    if estimates.streamer is not None:
        suffixes += ("_est", "_sigma") if estimates.with_sigma else ("_est",)
    if result.belief is not None:
        believed = dict(zip(("slope", "compliance"), np.asarray(result.belief, np.float64)[:n].T))
        for target in estimates.targets:
            rows[f"{target}_belief"] = believed[target]
        suffixes += ("_belief",)
    rows["controller"] = [controller] * n
    return estimates_frame(rows, estimates.targets, suffixes)


def walk_summary(result: Any, config: DatasetConfig, spec: WalkSpec, document: dict | None) -> dict[str, Any]:
    """``walk.json``: how the walk went (fell, when, how far, how fast) under which controller, on
    which ground."""
    terrain = config.sim.terrain
    return {
        "controller": spec.controller,
        "delay_s": float(spec.delay),
        "estimator": str(document["estimator"]["name"]) if document else None,
        "mode": spec.mode if document else None,
        "fell": bool(result.fell),
        "fall_time": None if result.fall_time is None else float(result.fall_time),
        "distance_m": float(result.distance),
        "speed_mps": walk_speed(result),
        "sim_seconds": float(result.sim_seconds),
        "clips": int(result.clips),
        "ground": {
            "seed": int(config.seed),
            "walk": NEW_WALK,
            "slope_max": float(terrain.slope_max),
            "stiffness": [float(terrain.stiffness[0]), float(terrain.stiffness[1])],
        },
    }
