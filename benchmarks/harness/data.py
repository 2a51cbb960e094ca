"""From a dataset folder to the window sets estimators see: feature and target selection, z-scoring.

``open_dataset`` is the harness's one entry: from a run spec to a ``Dataset`` (the folder, made or
checked, its manifest, the selected schema and the three window sets).

The harness, not the estimator, picks the feature group (``all``, ``state``, ``forces``) and the
targets (``both``, ``slope``, ``compliance``), reading groups from the manifest's schema, never
index ranges. Features and targets are z-scored with training statistics (section 4.3.2); a
constant column (two of the state values are) keeps its mean and gets a standard deviation of 1.

A run's ``label_source`` (the ``--label`` flag) picks which columns hold the targets' labels
(``vocabulary.label_columns``): the window sets' targets keep their names (``slope``,
``compliance``) whichever segment labels them.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from walkbench.estimators.windows import WindowSet
from walkbench.simulation.arguments import as_path
from walkbench.simulation.dataset import SPLITS, generate, load_manifest, load_split, make_config, verify
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.integrity import check_columns
from walkbench.simulation.progress import say
from walkbench.simulation.vocabulary import (
    FEATURE_GROUPS,
    LABEL_SOURCES,
    META_COLUMNS,
    TARGET_SETS,
    cpu_count,
    label_columns,
)

from .dataset_info import dataset_info
from .spec import RunSpec

#: The meta column (of ``META_COLUMNS``) saying whether the hip's label could be sensed at each
#: sample; a dataset made by an older walkbench lacks it.
LABEL_SEEN = "label_seen"


def select_features(manifest: dict, group: str) -> list[dict]:
    """The schema entries of a feature group."""
    if group not in FEATURE_GROUPS:
        raise ConfigError(f"unknown feature group {group!r}; known: {', '.join(FEATURE_GROUPS)}")
    schema = manifest["features"]
    return list(schema) if group == "all" else [f for f in schema if f["group"] == group]


def select_targets(targets: str) -> list[str]:
    if targets not in TARGET_SETS:
        raise ConfigError(f"unknown targets {targets!r}; known: {', '.join(TARGET_SETS)}")
    return list(TARGET_SETS[targets])


def label_sources(
    label_source: str, target_names: list[str], columns: list[str], folder: str | os.PathLike
) -> list[str]:
    """The split columns holding ``target_names``' labels from ``label_source`` (``ConfigError`` when
    the dataset lacks them: the ``stance`` labels exist only in datasets made by a newer walkbench)."""
    if label_source not in LABEL_SOURCES:
        raise ConfigError(f"unknown label source {label_source!r}; known: {', '.join(LABEL_SOURCES)}")
    sources = [label_columns(label_source)[name] for name in target_names]
    missing = [c for c in sources if c not in columns]
    if missing:
        raise ConfigError(
            f"{folder} has no {', '.join(missing)} column{'s' if len(missing) > 1 else ''} (made by an older "
            f"walkbench): --label {label_source} needs a dataset that labels it; use --label hip or make "
            "the dataset again"
        )
    return sources


@dataclass
class Splits:
    """The three window sets of one dataset for one feature/target selection."""

    train: WindowSet
    val: WindowSet
    test: WindowSet
    manifest: dict

    def __getitem__(self, split: str) -> WindowSet:
        return getattr(self, split)


@dataclass(frozen=True)
class Dataset:
    """A dataset folder opened for one run: its manifest, the selected features' schema and the splits."""

    folder: Path
    manifest: dict[str, Any]
    schema: list[dict[str, Any]]  # the manifest's entries of the selected feature group, in order
    splits: Splits

    @property
    def hash(self) -> str:
        return str(self.manifest["hash"])


def profile_dataset(profile: str, *, progress: bool = False) -> Path:
    """The profile's dataset folder in the cache, generated on all cores unless it is there (then reused)."""
    return generate(make_config(profile), jobs=cpu_count(), progress=progress, log=say if progress else None)


def open_dataset(spec: RunSpec, *, progress: bool = False) -> Dataset:
    """The dataset a run trains on, ready: ``spec.data`` checked (checksums and schema), or the
    profile's made or reused, then its window sets for the spec's window, features and targets."""
    if spec.data is not None:
        folder = Path(spec.data)
        manifest = verify(folder)
    else:
        folder = profile_dataset(spec.profile, progress=progress)
        manifest = load_manifest(folder)
    return load_dataset(
        folder,
        window=spec.window,
        features=spec.features,
        targets=spec.targets,
        label_source=spec.label_source,
        manifest=manifest,
    )


def _standardise(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = values.mean(axis=0, dtype=np.float64)
    std = values.std(axis=0, dtype=np.float64)
    std = np.where(std < 1e-8, 1.0, std)  # constant columns: centre them, do not divide by ~0
    return mean, std


def load_splits(
    folder: str | os.PathLike,
    *,
    window: int,
    features: str = "all",
    targets: str = "both",
    frames: dict | None = None,
    stats: dict | None = None,
    label_source: str = "hip",
    label: str | None = None,
) -> Splits:
    """Window sets for train/val/test. ``stats`` (from another dataset's training split) overrides
    the z-scoring statistics, as ``bench eval`` needs when testing a model on new walks.
    ``label_source`` (``hip`` or ``stance``) names the segment each sample's targets are labelled
    with; ``label`` is its deprecated spelling."""
    folder = as_path(folder, "folder")
    if label is not None:
        warnings.warn(
            "load_splits(label=...) is load_splits(label_source=...); label goes in walkbench 0.3",
            DeprecationWarning,
            stacklevel=2,
        )
        label_source = label
    return load_dataset(
        folder, window=window, features=features, targets=targets, frames=frames, stats=stats, label_source=label_source
    ).splits


def load_dataset(
    folder: str | os.PathLike,
    *,
    window: int,
    features: str = "all",
    targets: str = "both",
    frames: dict | None = None,
    stats: dict | None = None,
    manifest: dict | None = None,
    label_source: str = "hip",
) -> Dataset:
    """``load_splits`` with the rest of what it read: the manifest (read here unless given) and schema."""
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise ConfigError(f"window must be a whole number >= 1, got {window}")
    manifest = manifest if manifest is not None else load_manifest(folder)
    longest = max((int(w.get("samples", 0)) for w in manifest.get("walks", []) if isinstance(w, dict)), default=None)
    if longest is not None and window > longest:  # said now, not after every split is read and windowed
        raise ConfigError(f"window {window} is longer than the longest walk of {folder} ({longest} samples)")
    info = dataset_info(manifest)
    schema = select_features(manifest, features)
    target_names = select_targets(targets)
    names = [f["name"] for f in schema]
    frames = frames or {split: load_split(folder, split) for split in SPLITS}
    for split, frame in frames.items():
        check_columns(Path(folder), manifest, list(frame.columns), split)
        sources = label_sources(label_source, target_names, list(frame.columns), folder)
    if stats is None:
        train = frames["train"]
        f_mean, f_std = _standardise(train[names].to_numpy(np.float64))
        t_mean, t_std = _standardise(train[sources].to_numpy(np.float64))
    else:
        f_mean, f_std, t_mean, t_std = (
            np.asarray(stats[k]) for k in ("feature_mean", "feature_std", "target_mean", "target_std")
        )
    sets = {}
    for split in SPLITS:
        frame = frames[split]
        walk_ids = frame["episode"].to_numpy()
        change = np.flatnonzero(np.diff(walk_ids)) + 1
        walk_starts = np.concatenate([[0], change, [len(frame)]]).astype(np.int64)
        sets[split] = WindowSet(
            features=((frame[names].to_numpy(np.float64) - f_mean) / f_std).astype(np.float32),
            targets=((frame[sources].to_numpy(np.float64) - t_mean) / t_std).astype(np.float32),
            walk_starts=walk_starts,
            window=window,
            schema=schema,
            target_names=target_names,
            feature_mean=f_mean,
            feature_std=f_std,
            target_mean=t_mean,
            target_std=t_std,
            manifest=manifest,
            meta={c: frame[c].to_numpy() for c in META_COLUMNS if c in frame},
            info=info,
        )
    return Dataset(Path(folder), manifest, schema, Splits(sets["train"], sets["val"], sets["test"], manifest))


def stats_of(window_set: WindowSet) -> dict:
    """The z-scoring statistics of a window set, JSON-able (saved with a run for ``bench eval``)."""
    return {
        "feature_mean": window_set.feature_mean.tolist(),
        "feature_std": window_set.feature_std.tolist(),
        "target_mean": window_set.target_mean.tolist(),
        "target_std": window_set.target_std.tolist(),
        "features": [f["name"] for f in window_set.schema],
        "targets": list(window_set.target_names),
        "feature_schema": [dict(f) for f in window_set.schema],
    }
