"""The shared dataset: many walks, split by walk into train/val/test, written as parquet files.

A dataset folder holds ``manifest.json`` and ``train.parquet``, ``val.parquet``, ``test.parquet``.
A parquet row is one 30 Hz sample: ``episode``, ``t``, the 45 features, the 2 labels under the hip
(``slope``, ``compliance``), the 2 under the stance foot (``slope_stance``, ``compliance_stance``)
and the meta columns ``hip_x``, ``segment``, ``boundary_dist``, ``fsm_state``, ``label_seen``. The
same config and seed give the same content ``hash`` whatever the number of jobs.

Format 2 (this code) added the stance labels and ``label_seen``; the manifest names them
(``label_columns``, ``meta``). A format-1 folder (made by earlier code) still verifies and loads,
its splits without those columns: ``label_sources`` and ``has_observability`` tell the two apart.

The walks are walked blind, by the oracle-adapted gait, or (``controller`` ``estimated``) by a
``belief.Gait`` the caller hands ``generate``: an estimator's model, whose identity the manifest
records under ``gait`` and the cache key includes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import hashlib
import json
import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import cache, integrity, jsonio, lock, outputs
from .arguments import as_path
from .atomic import atomic_folder
from .belief import Gait
from .config import PROFILES, DatasetConfig, SimConfig, from_dict
from .errors import ConfigError, DatasetError, GenerationInterrupted, UnusableData, WalkbenchError
from .parallel import connect as connect  # re-exported: the harness checks a dask address with it
from .parallel import fan_out
from .sensors import LABELS, META, feature_schema
from .terrain import walk_terrain
from .version import code_version
from .vocabulary import BACKENDS, DATASET_CONTROLLERS, LABEL_SOURCES, label_columns
from .walks import WalkStore

SPLITS = ("train", "val", "test")
MANIFEST = "manifest.json"
FORMAT = 2  # dataset folder layout version: 2 added the stance labels and label_seen
FORMATS = (1, 2)  # the layouts this code reads


def make_config(
    profile: str = "quick",
    *,
    episodes: int | None = None,
    seconds: float | None = None,
    seed: int = 0,
    slope_max: float | None = None,
    stiffness: tuple[float, float] | None = None,
    controller: str = "blind",
    segment_length: float | None = None,
) -> DatasetConfig:
    """A dataset config from a named profile with optional overrides, validated."""
    if not isinstance(profile, str) or profile not in PROFILES:
        raise ConfigError(f"unknown profile {profile!r}; known: {', '.join(PROFILES)}")
    values = dict(PROFILES[profile])
    if episodes is not None:
        values["episodes"] = episodes
    if seconds is not None:
        values["seconds"] = seconds
    sim = SimConfig()
    terrain = sim.terrain
    if slope_max is not None:
        terrain = dataclasses.replace(terrain, slope_max=float(slope_max))
    if stiffness is not None:
        terrain = dataclasses.replace(terrain, stiffness=(float(stiffness[0]), float(stiffness[1])))
    if segment_length is not None:
        terrain = dataclasses.replace(terrain, segment_length=segment_length)
    # The seed as given, never rounded: validate_config refuses 1.5, "7" or True.
    config = DatasetConfig(seed=seed, sim=dataclasses.replace(sim, terrain=terrain), controller=controller, **values)
    validate_config(config)
    return config


#: Upper bounds on a request: beyond them a typo (an extra zero) would run for days or fill the disk.
MAX_EPISODES = 100_000
MAX_SECONDS = 3600.0  # s a walk
MIN_SECONDS = 0.5  # s a walk: shorter gives no sample to learn from
MAX_STIFFNESS = 1e6  # N/m
MIN_SEGMENT, MAX_SEGMENT = 0.5, 100.0  # m a terrain segment: about a step, and a walk's length
MAX_SEED = 2**32 - 1  # numpy and torch both take seeds in [0, 2**32)
MAX_JOBS = 1024


def is_whole(value) -> bool:
    """An integer (numpy's too), not a bool: what a count or a seed must be."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def is_number(value) -> bool:
    """A real number (numpy's too), not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def validate_config(config: DatasetConfig) -> None:
    """Raise ``ConfigError`` for values no walk can be made from (before any walk is simulated)."""
    if not is_whole(config.episodes) or config.episodes < 1:
        raise ConfigError(f"episodes must be a positive whole number, got {config.episodes}")
    if config.episodes < 3:
        raise ConfigError(f"episodes must be at least 3 (one walk each for train, val and test), got {config.episodes}")
    if config.episodes > MAX_EPISODES:
        raise ConfigError(f"episodes must be at most {MAX_EPISODES}, got {config.episodes}")
    if not is_number(config.seconds) or not math.isfinite(config.seconds) or config.seconds <= 0:
        raise ConfigError(f"seconds must be positive, got {config.seconds}")
    if not MIN_SECONDS <= config.seconds <= MAX_SECONDS:
        raise ConfigError(f"seconds must be between {MIN_SECONDS} and {MAX_SECONDS:.0f} a walk, got {config.seconds}")
    if not is_whole(config.seed) or not 0 <= config.seed <= MAX_SEED:
        raise ConfigError(f"seed must be a whole number in [0, 2**32), got {config.seed}")
    terrain = config.sim.terrain
    if not is_number(terrain.slope_max) or not 0 <= terrain.slope_max < 45:
        raise ConfigError(f"slope-max must be in [0, 45) degrees, got {terrain.slope_max}")
    length = terrain.segment_length
    if not (is_number(length) and MIN_SEGMENT <= length <= MAX_SEGMENT):
        raise ConfigError(f"segment length must be in [{MIN_SEGMENT:g}, {MAX_SEGMENT:g}] m, got {length}")
    lo, hi = terrain.stiffness
    if not (is_number(lo) and is_number(hi) and 0 < lo <= hi <= MAX_STIFFNESS):
        raise ConfigError(f"stiffness must be LO HI with 0 < LO <= HI <= {MAX_STIFFNESS:.0e} (N/m), got {lo} {hi}")
    if config.controller not in DATASET_CONTROLLERS:
        raise ConfigError(f"unknown dataset controller {config.controller!r}; known: {', '.join(DATASET_CONTROLLERS)}")
    if len(config.split_fractions) != 3 or abs(sum(config.split_fractions) - 1) > 1e-9:
        raise ConfigError(f"split fractions must be three numbers summing to 1, got {config.split_fractions}")
    dt, rate = config.sim.body.dt, config.sim.sensors.rate_hz
    if not (is_number(dt) and math.isfinite(dt) and 0 < dt <= 0.01):
        raise ConfigError(f"the physics step dt must be in (0, 0.01] s, got {dt}")
    if not (is_number(rate) and math.isfinite(rate) and 0 < rate <= 1 / dt):
        raise ConfigError(f"the sensor rate must be in (0, 1/dt] Hz, got {rate}")


def validate_options(config: DatasetConfig, jobs, backend: str, address: str | None, gait: Gait | None = None) -> int:
    """Check a generation request whole, before any work; return the jobs to use (at most one a walk)."""
    validate_config(config)
    check_gait(config, gait)
    validate_parallel(jobs, backend, address)
    return min(int(jobs), config.episodes)


def check_gait(config: DatasetConfig, gait: Gait | None) -> None:
    """``ConfigError`` unless a gait is given exactly when the config's controller is ``estimated``."""
    if config.controller == "estimated" and gait is None:
        raise ConfigError("an estimated gait needs the run whose model walks it: --controller estimated --run RUN")
    if config.controller != "estimated" and gait is not None:
        raise ConfigError(f"a model walks the estimated gait only; the controller is {config.controller}")


def validate_parallel(jobs, backend: str, address: str | None) -> None:
    """Check a parallel map's request (walks here, suite cells in the harness): jobs, backend, address."""
    if not is_whole(jobs) or jobs < 1:
        raise ConfigError(f"jobs must be a positive whole number, got {jobs}")
    if jobs > MAX_JOBS:
        raise ConfigError(f"jobs must be at most {MAX_JOBS}, got {jobs}")
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if address is not None and backend != "dask":
        raise ConfigError(f"--address {address} is only used with --backend dask")
    if address is not None and not str(address).strip():
        raise ConfigError("--address is empty")


def split_sizes(config: DatasetConfig) -> dict[str, int]:
    """Walks per split: val and test get their fraction (at least one), train the rest."""
    n = config.episodes
    val = max(1, round(config.split_fractions[1] * n))
    test = max(1, round(config.split_fractions[2] * n))
    return {"train": n - val - test, "val": val, "test": test}


def config_key(config: DatasetConfig, gait: Gait | None = None) -> str:
    """Hash of everything that produced the data (config, code version and the gait's model, if
    any): the cache key."""
    produced = {"config": config.to_dict(), "code": code_version()}
    if gait is not None:
        produced["gait"] = gait.identity()
    text = json.dumps(produced, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def simulate_walk(
    sim: SimConfig, seconds: float, seed: int, index: int, controller: str = "blind", gait: Gait | None = None
) -> dict:
    """Simulate walk ``index`` of a dataset, by ``gait`` where given (opened here, once a walk),
    else by the gait ``controller`` names (``gait_belief``); a plain function so that any worker
    can run it.

    ``sim`` travels to the worker as the frozen dataclass itself (it pickles), not rebuilt from a
    dict a walk.
    """
    from .belief import gait_belief
    from .walking import simulate

    on_sample, belief = gait.open(sim) if gait is not None else (None, gait_belief(controller))
    terrain = walk_terrain(sim.terrain, seconds, seed, index)
    walk = simulate(sim, terrain, seconds, on_sample=on_sample, belief=belief)
    return {
        "episode": index,
        "features": walk.features.astype(np.float32),
        "labels": walk.labels,
        "t": walk.t,
        "hip_x": walk.hip_x,
        "segment": walk.segment,
        "boundary_dist": walk.boundary_dist,
        "fsm_state": walk.fsm_state,
        "label_seen": walk.label_seen,
        "stance_labels": walk.stance_labels,
        "fell": walk.fell,
        "fall_time": walk.fall_time,
        "distance": walk.distance,
        "sim_seconds": walk.sim_seconds,
    }


def _progress(total: int, enabled: bool, desc: str):
    from .progress import progress_bar

    return progress_bar(total, desc, "walk", enabled=enabled)


def _simulate_all(
    config: DatasetConfig,
    indices: list[int],
    jobs: int,
    backend: str,
    address: str | None,
    progress: bool,
    on_result=None,
    gait: Gait | None = None,
) -> list[dict]:
    """Simulate the walks ``indices`` (by ``gait``, if given); ``on_result(walk)`` is called here, in
    this process, as each one arrives (so a killed worker loses only the walk it was simulating)."""
    args = [(config.sim, config.seconds, config.seed, k, config.controller, gait) for k in indices]
    results = []
    jobs = min(jobs, max(len(args), 1))  # one walk (a resumed run's last) runs here
    with (
        _progress(len(args), progress, "walks") as bar,
        contextlib.closing(fan_out(simulate_walk, args, jobs=jobs, backend=backend, address=address)) as walks,
    ):
        for result in walks:
            if on_result is not None:
                on_result(result)
            results.append(result)
            bar.update()
    return sorted(results, key=lambda r: r["episode"])


def check_usable(config: DatasetConfig, results: list[dict], frames: dict) -> None:
    """``UnusableData`` when the walks hold nothing to learn from: every walk fell, or a split is empty.

    Written anyway, such a folder would train estimators on a few falling steps (or on nothing) and
    report numbers that mean nothing; the config (terrain too hard, walks too short) is what to change.
    """
    fell = sum(bool(r["fell"]) for r in results)
    samples = sum(len(r["t"]) for r in results)
    empty = [split for split in SPLITS if len(frames[split]) == 0]
    if fell == len(results) or samples == 0 or empty:
        terrain = config.sim.terrain
        raise UnusableData(
            f"no usable data: {fell} of {len(results)} walks fell ({samples} samples kept) with "
            f"slope-max {terrain.slope_max} deg, stiffness {terrain.stiffness[0]:g}-"
            f"{terrain.stiffness[1]:g} N/m, {config.seconds:g} s walks"
            f"{'; no sample in ' + ', '.join(empty) if empty else ''}; nothing was written"
        )


def _frame(results: list[dict], indices: list[int], schema: list[dict]):
    import pandas as pd

    by_id = {r["episode"]: r for r in results}
    parts = [by_id[k] for k in indices]
    columns: dict[str, np.ndarray] = {}
    columns["episode"] = np.concatenate([np.full(len(r["t"]), r["episode"], np.int64) for r in parts])
    columns["t"] = np.concatenate([r["t"] for r in parts])
    features = np.concatenate([r["features"] for r in parts]).reshape(-1, len(schema))
    for k, f in enumerate(schema):
        columns[f["name"]] = features[:, k]
    for source, key in zip(LABEL_SOURCES, ("labels", "stance_labels")):
        labels = np.concatenate([r[key] for r in parts]).reshape(-1, len(LABELS))
        names = label_columns(source)
        for k, label in enumerate(LABELS):
            columns[names[label["name"]]] = labels[:, k]
    for name in META[2:]:
        columns[name] = np.concatenate([r[name] for r in parts])
    return pd.DataFrame(columns)


def content_hash(frames: dict) -> str:
    """sha256 over every split's column names and values, in a fixed order."""
    digest = hashlib.sha256()
    for split in SPLITS:
        frame = frames[split]
        digest.update(split.encode())
        for name in frame.columns:
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(frame[name].to_numpy()).tobytes())
    return digest.hexdigest()


def walk_store(config: DatasetConfig, gait: Gait | None = None) -> WalkStore:
    """Where the finished walks of ``config`` (by ``gait``) are kept until its dataset is written."""
    schema = feature_schema(config.sim.body.n_sole_vertices, config.sim.sensors.force_block)
    return WalkStore(cache.walks_cache() / config_key(config, gait), len(schema), len(LABELS))


def generate(
    config: DatasetConfig,
    out: str | os.PathLike | None = None,
    *,
    jobs: int = 1,
    backend: str = "loky",
    address: str | None = None,
    progress: bool = False,
    log=None,
    gait: Gait | None = None,
) -> Path:
    """Make (or reuse) the dataset for ``config`` and return its folder.

    ``gait``: what walks a config whose controller is ``estimated`` (and only such a config).

    With ``out`` None the folder is ``<cache>/datasets/<config key>``; an existing complete folder
    there is checked and reused. The folder is written under a temporary name and renamed at the
    end, so an interrupted run never leaves a folder that looks complete. Finished walks are kept
    (see ``walkbench.simulation.walks``) until the folder is written: an interrupted run raises
    ``GenerationInterrupted`` and a rerun simulates only the walks that are missing. Two
    generations of one config at once take turns; the second reuses what the first wrote.
    ``log(message)`` hears about waiting, resuming and reusing.
    """
    if not isinstance(config, DatasetConfig):
        raise ConfigError(f"generate takes a DatasetConfig (make_config), got {type(config).__name__} {config!r:.60}")
    if out is not None:
        out = as_path(out, "out")
    jobs = validate_options(config, jobs, backend, address, gait)
    say = log or (lambda message: None)
    key = config_key(config, gait)
    target = Path(out) if out is not None else cache.dataset_cache() / key
    if reusable(target, key):  # a complete dataset is reused, also from a folder that cannot be written
        return target
    outputs.check_location(target, "--out" if out is not None else "the dataset cache")
    outputs.check_location(cache.walks_cache(), "the walk cache")
    store = walk_store(config, gait)
    with lock.exclusive(
        store.folder.with_name(f"{key}.lock"),
        on_wait=lambda: say("waiting for another generation of the same config to finish"),
    ):
        if reusable(target, key):
            say(f"reusing {target}: another generation of the same config wrote it meanwhile")
            return target
        store.open()  # before any walk: a folder there that is not walkbench's is refused now
        try:
            results = _all_walks(config, store, target, jobs, backend, address, progress, say, gait)
            if _publish(config, key, results, target, gait):
                say(f"reusing {target}: another generation of the same config wrote it meanwhile")
        except KeyboardInterrupt:
            raise GenerationInterrupted(store.count(), config.episodes, store.folder) from None
        store.remove()
    return target


def _all_walks(
    config: DatasetConfig, store, target: Path, jobs: int, backend: str, address, progress, say, gait: Gait | None
) -> list:
    """Every walk of ``config``, in walk order: those ``store`` kept from an earlier run, and the
    rest simulated now (each saved to ``store`` as it arrives, so an interruption loses only the
    walks in progress)."""
    kept = store.load_all(range(config.episodes))
    if kept:
        say(f"resuming: {len(kept)} of {config.episodes} walks kept from an earlier run")
    todo = [e for e in range(config.episodes) if e not in kept]
    if todo and address is not None:
        connect(address).close()  # a dead scheduler is its one line, before the plan is said
    if todo:
        say(_plan(config, len(todo), jobs, target))
    try:
        new = _simulate_all(config, todo, jobs, backend, address, progress, on_result=store.save, gait=gait)
    except Exception as exc:
        if _worker_died(exc):
            raise DatasetError(
                f"a simulation worker stopped ({type(exc).__name__}); {store.count()} of "
                f"{config.episodes} walks are kept in {store.folder}; run the same command again to resume"
            ) from None
        raise
    return sorted([*kept.values(), *new], key=lambda r: r["episode"])


#: Simulated seconds a job walks per wall second, measured on the 2-core machines this was written
#: on (the paper dataset, 6.3 h of walking, took about 9 minutes on 2 jobs): for the estimate only.
SIM_SPEED = 21.0


def _plan(config: DatasetConfig, walks: int, jobs: int, target: Path) -> str:
    """The line said before walks are simulated: what is made, how big, about how long."""
    simulated = walks * config.seconds
    parallel = max(1, min(jobs, walks))
    minutes = simulated / SIM_SPEED / parallel / 60
    took = f"about {minutes:.0f} min" if minutes >= 1 else "under a minute"
    return (
        f"making {target}: {walks} walk(s) of {config.seconds:g} s ({_duration(simulated)} of walking) "
        f"on {parallel} job(s), {took} on an idle machine"
    )


def _duration(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.1f} min"


def reusable(target: Path, key: str) -> bool:
    """Whether ``target`` already holds the dataset of ``key`` (checked); an error if it holds anything else."""
    if not (target.is_dir() and any(target.iterdir())):
        return False
    manifest = load_manifest(target)
    if manifest.get("key") != key:
        raise ConfigError(f"{target} already holds a different dataset; choose another --out or remove it")
    verify(target)
    return True


def _publish(config: DatasetConfig, key: str, results: list[dict], target: Path, gait: Gait | None) -> bool:
    """Write the dataset beside ``target`` and rename it into place. True if another process got
    there first with the same dataset (which is then reused); ours is discarded."""
    return publish(target, key, lambda staging: _write(config, key, results, staging, gait=gait))


def publish(target: Path, key: str, write: Callable[[Path], None]) -> bool:
    """Run ``write(staging)`` on a folder beside ``target`` and rename it into place. True if another
    process got there first with the dataset of ``key`` (which is then reused); ours is discarded."""
    try:
        with atomic_folder(target) as staging:
            write(staging)
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST) or not reusable(target, key):
            raise
        return True
    return False


def write_files(folder: Path, frames: dict, manifest: dict) -> None:
    """Write the splits' ``frames`` and then ``manifest`` (given their checksums and the schema
    hash) into ``folder``, and mark it as walkbench's."""
    for split, frame in frames.items():
        frame.to_parquet(folder / f"{split}.parquet", index=False)
    manifest["files"] = {f"{split}.parquet": integrity.file_sha256(folder / f"{split}.parquet") for split in frames}
    manifest["schema_hash"] = integrity.schema_hash(manifest)
    # The manifest is written last: a folder without one is never taken for a dataset.
    jsonio.write(folder / MANIFEST, manifest)
    outputs.write_marker(folder, outputs.DATASET)  # what walkbench wrote, for `bench cache clear`


def split_entry(episodes: list[int], frame, rate_hz: float) -> dict:
    """A split's manifest entry: its walks, samples and seconds."""
    return {"episodes": episodes, "samples": int(len(frame)), "seconds": round(len(frame) / rate_hz, 2)}


def falls_entry(walks: list[dict]) -> dict:
    """The manifest's ``falls`` entry of its ``walks`` entries."""
    fallen = [int(w["episode"]) for w in walks if w.get("fell")]
    return {"count": len(fallen), "episodes": fallen, "rate": round(len(fallen) / max(1, len(walks)), 4)}


def _worker_died(exc: BaseException) -> bool:
    """Whether ``exc`` says that a worker process died (killed, out of memory), not that a walk failed."""
    from concurrent.futures.process import BrokenProcessPool

    from joblib.externals.loky.process_executor import TerminatedWorkerError

    return isinstance(exc, (TerminatedWorkerError, BrokenProcessPool))


def _write(config: DatasetConfig, key: str, results: list[dict], folder: Path, gait: Gait | None = None) -> None:
    schema = feature_schema(config.sim.body.n_sole_vertices, config.sim.sensors.force_block)
    sizes = split_sizes(config)
    order = np.random.default_rng([config.seed, 2**31]).permutation(config.episodes).tolist()
    assignment, start = {}, 0
    for split in SPLITS:
        assignment[split] = sorted(order[start : start + sizes[split]])
        start += sizes[split]
    frames = {split: _frame(results, assignment[split], schema) for split in SPLITS}
    check_usable(config, results, frames)
    split_of = {e: s for s, ids in assignment.items() for e in ids}
    walks = [
        {
            "episode": r["episode"],
            "split": split_of[r["episode"]],
            "samples": int(len(r["t"])),
            "fell": bool(r["fell"]),
            "fall_time": r["fall_time"],
            "distance_m": round(float(r["distance"]), 4),
            "mean_speed": round(float(r["distance"]) / r["sim_seconds"], 4) if r["sim_seconds"] else 0.0,
        }
        for r in results
    ]
    manifest = {
        "format": FORMAT,
        "key": key,
        "code_version": code_version(),
        "config": config.to_dict(),
        "seed": config.seed,
        "hash": content_hash(frames),
        "features": schema,
        "labels": list(LABELS),
        "label_columns": {source: label_columns(source) for source in LABEL_SOURCES},
        "meta": list(META),
        "splits": {s: split_entry(assignment[s], frames[s], config.sim.sensors.rate_hz) for s in SPLITS},
        "falls": falls_entry(walks),
        "walks": walks,
        "physics": physics(config),
        **({"gait": gait.identity()} if gait is not None else {}),
    }
    write_files(folder, frames, manifest)


def physics(config: DatasetConfig) -> dict:
    """The physical constants a manifest records (what a physical model of the walker reads)."""
    body = config.sim.body
    return {
        "gravity": body.gravity,
        "dt": body.dt,
        "rate_hz": config.sim.sensors.rate_hz,
        "total_mass": body.torso_mass + 2 * (body.upper_leg_mass + body.lower_leg_mass + body.foot_mass),
        "sole_vertices": body.n_sole_vertices,
        "kd_ratio": config.sim.contact.kd_ratio,
        "mu": config.sim.contact.mu,
    }


def _check_meaning(folder: Path, manifest: dict, frames: dict) -> None:
    """For a folder without checksums: its manifest's config, physics and walk list agree with each
    other and with the data (the content hash covers the data only, not what the manifest says of it)."""
    edited = "(an edited manifest?); remove it or run `bench cache clear`"
    try:
        config = from_dict(DatasetConfig, manifest["config"])
        validate_config(config)
    except (WalkbenchError, KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{folder}/manifest.json: its config is not one walkbench writes ({exc}) {edited}") from None
    if "physics" in manifest and manifest["physics"] != jsonio.finite(physics(config)):
        raise DatasetError(f"{folder}/manifest.json: its physics are not its config's {edited}")
    walks = manifest.get("walks")
    if walks is not None:
        if not isinstance(walks, list) or len(walks) != config.episodes or not all(isinstance(w, dict) for w in walks):
            raise DatasetError(
                f"{folder}/manifest.json: its walk list does not have the config's {config.episodes} walks {edited}"
            )
        for split, frame in frames.items():
            counts = frame.groupby("episode").size().to_dict() if len(frame) else {}
            listed = {w.get("episode"): w.get("samples") for w in walks if w.get("split") == split}
            if counts != listed:
                raise DatasetError(
                    f"{folder}/manifest.json: its walk list does not match {split}.parquet's walks {edited}"
                )
    terrain = config.sim.terrain
    lo, hi = terrain.stiffness
    for split, frame in frames.items():
        if len(frame) and (
            frame["slope"].abs().max() > terrain.slope_max + 1e-6
            or frame["compliance"].min() < lo - 1e-6
            or frame["compliance"].max() > hi + 1e-6
        ):
            raise DatasetError(f"{folder}/{split}.parquet holds labels outside its config's ground {edited}")


def load_manifest(folder: str | os.PathLike) -> dict:
    """Read and check a dataset's manifest; ``DatasetError`` if it is missing or malformed."""
    path = Path(folder) / MANIFEST
    manifest = jsonio.read(
        path, missing=f"{folder} is not a dataset folder (no {MANIFEST})", hint="remove it or run `bench cache clear`"
    )
    required = ("format", "key", "config", "seed", "hash", "features", "labels", "splits", "falls")
    missing = [k for k in required if not isinstance(manifest, dict) or k not in manifest]
    if missing:
        raise DatasetError(f"{path} is incomplete (no {', '.join(missing)}); remove it or run `bench cache clear`")
    _check_manifest_types(path, manifest)
    return manifest


def _check_manifest_types(path: Path, manifest: dict) -> None:
    """The entries readers index into have the shapes they expect (an edited file may not)."""
    features = manifest["features"]
    if not isinstance(features, list) or not all(
        isinstance(f, dict) and all(isinstance(f.get(k), str) for k in ("name", "group", "unit")) for f in features
    ):
        raise DatasetError(f"{path}: features must be a list of {{name, group, unit}} entries")
    names = [f["name"] for f in features]
    if len(set(names)) != len(names):
        raise DatasetError(f"{path}: features name a column twice")
    splits = manifest["splits"]
    if not isinstance(splits, dict) or not all(
        isinstance(splits.get(s), dict) and isinstance(splits[s].get("samples"), int) for s in SPLITS
    ):
        raise DatasetError(f"{path}: splits must give train, val and test with their samples")
    if not isinstance(manifest["hash"], str) or not isinstance(manifest["config"], dict):
        raise DatasetError(f"{path}: hash must be a string and config a table")


def label_sources(manifest: dict) -> tuple[str, ...]:
    """The label sources (``vocabulary.LABEL_SOURCES``) whose columns a dataset's splits hold.

    A format-2 manifest lists them under ``label_columns``; a format-1 folder has the hip labels only.
    """
    recorded = manifest.get("label_columns")
    if not isinstance(recorded, dict):
        return ("hip",)
    return tuple(source for source in LABEL_SOURCES if recorded.get(source) == label_columns(source))


def has_observability(manifest: dict) -> bool:
    """Whether a dataset's splits hold the ``label_seen`` column (format 2 on; not format 1)."""
    meta = manifest.get("meta")
    return isinstance(meta, list) and "label_seen" in meta


def load_split(folder: str | os.PathLike, split: str):
    """One split as a pandas DataFrame."""
    import pandas as pd

    if split not in SPLITS:
        raise DatasetError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
    path = Path(folder) / f"{split}.parquet"
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for truncated or foreign files
        raise DatasetError(
            f"{path} cannot be read ({exc.__class__.__name__}); remove the folder or run `bench cache clear`"
        ) from None


def verify(folder: str | os.PathLike) -> dict:
    """Check that a dataset folder is complete and unchanged; return its manifest. Done on every load.

    The manifest's meaning (schema, config, key) is checked against its recorded ``schema_hash`` and
    every parquet file against its recorded sha256. A folder written before checksums were recorded
    (no ``files``) gets the full check instead: every split read, its columns matched to the
    manifest's schema and the content hash recomputed.
    """
    folder = Path(folder)
    manifest = load_manifest(folder)
    integrity.check_schema(folder, manifest)
    if manifest["format"] not in FORMATS:
        raise DatasetError(
            f"{folder} has dataset format {manifest['format']!r}; this walkbench reads formats "
            f"{', '.join(map(str, FORMATS))} (made by newer code?)"
        )
    if "files" in manifest:  # written with checksums: then its schema_hash was written too
        if "schema_hash" not in manifest:
            raise DatasetError(
                f"{folder}/manifest.json has file checksums but no schema_hash (an edited "
                f"manifest?); remove the folder or run `bench cache clear`"
            )
        integrity.check_files(folder, manifest["files"], tuple(f"{split}.parquet" for split in SPLITS))
        return manifest
    integrity.check_groups(folder, manifest)
    frames = {split: load_split(folder, split) for split in SPLITS}
    for split, frame in frames.items():
        integrity.check_columns(folder, manifest, list(frame.columns), split)
        expected = manifest["splits"].get(split, {}).get("samples")
        if expected != len(frame):
            raise DatasetError(f"{folder}/{split}.parquet has {len(frame)} samples, the manifest says {expected}")
    if content_hash(frames) != manifest["hash"]:
        raise DatasetError(f"{folder} does not match its manifest hash; remove it or run `bench cache clear`")
    _check_meaning(folder, manifest, frames)
    return manifest
