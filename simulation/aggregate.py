"""One dataset's walks added to another's training split: the data of a DAgger round.

``aggregate(base, added)`` writes a dataset folder whose ``train.parquet`` holds the base's
training walks and every walk of ``added`` (its three splits), and whose ``val.parquet`` and
``test.parquet`` are the base's own: an estimator trained on it is validated and tested on the
walks its predecessor was, so their offline numbers compare. The added walks are renumbered
after the base's (walk ``k`` of ``added`` becomes ``k`` plus one more than the base's largest).

The manifest is the base's, with its splits, walks, falls, content ``hash``, checksums and
``code_version`` those of the new folder; ``config`` and ``seed`` stay the base's (they made the val
and test walks and the ground both share) and ``aggregate`` records what was joined: each dataset's
key, content hash, seed and gait. The two must share the simulator config (body, sensors, ground)
and the layout (format, features, label columns), or their samples would not mean the same, and
be walked on different seeds: on the same seed the added walks would walk the ground of the base's
val and test walks. Either is a ``ConfigError`` before anything is written. The folder's key is a
hash of both keys and content hashes and the code, so the same two datasets are aggregated once and
reused from the cache after.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from . import cache, outputs
from .arguments import as_path
from .dataset import SPLITS, content_hash, falls_entry, load_split, publish, reusable, split_entry, verify, write_files
from .errors import ConfigError
from .version import code_version

#: The manifest entries two datasets must share for their samples to mean the same.
LAYOUT = ("format", "features", "labels", "label_columns", "meta")


def aggregate_key(base: dict, added: dict) -> str:
    """The key of ``added``'s walks joined to ``base``'s training split (their manifests)."""
    parts = ("aggregate", base["key"], base["hash"], added["key"], added["hash"], code_version())
    return hashlib.sha256(":".join(parts).encode()).hexdigest()[:16]


def check_joinable(base: Path, added: Path, base_manifest: dict, added_manifest: dict) -> None:
    """``ConfigError`` unless ``added``'s walks can join ``base``'s (see the module's docstring)."""
    if base_manifest["config"]["sim"] != added_manifest["config"]["sim"]:
        raise ConfigError(f"{added} is walked on another simulator config than {base}; their samples cannot be joined")
    differ = [k for k in LAYOUT if base_manifest.get(k) != added_manifest.get(k)]
    if differ:
        raise ConfigError(f"{added} has another {differ[0]} than {base}; their samples cannot be joined")
    if base_manifest["seed"] == added_manifest["seed"]:
        raise ConfigError(
            f"{added} is walked on the seed of {base} ({base_manifest['seed']}): its walks would walk the ground "
            "of the base's val and test walks; walk it on another seed"
        )


def aggregate(base: str | os.PathLike, added: str | os.PathLike, out: str | os.PathLike | None = None) -> Path:
    """Write (or reuse) ``added``'s walks joined to ``base``'s training split; return its folder
    (default ``<cache>/datasets/<aggregate key>``). Both are verified first."""
    base, added = as_path(base, "base"), as_path(added, "added")
    out = as_path(out, "out") if out is not None else None
    base_manifest, added_manifest = verify(base), verify(added)
    check_joinable(base, added, base_manifest, added_manifest)
    key = aggregate_key(base_manifest, added_manifest)
    target = out if out is not None else cache.dataset_cache() / key
    if reusable(target, key):
        return target
    outputs.check_location(target, "--out" if out is not None else "the dataset cache")
    frames = {split: load_split(base, split) for split in SPLITS}
    offset = 1 + max(int(frame["episode"].max()) for frame in frames.values() if len(frame))
    joined = _concat([load_split(added, split) for split in SPLITS]).sort_values("episode", kind="stable")
    joined["episode"] += offset
    frames["train"] = _concat([frames["train"], joined])  # in walk order: the added walks' numbers come after
    manifest = _manifest(base_manifest, added_manifest, key, frames, offset)
    publish(target, key, lambda staging: write_files(staging, frames, manifest))
    return target


def _concat(frames: list):
    import pandas as pd

    return pd.concat(frames, ignore_index=True)


def _manifest(base: dict, added: dict, key: str, frames: dict, offset: int) -> dict:
    """The joined folder's manifest (its checksums are added when its files are written)."""
    rate = float(base["config"]["sim"]["sensors"]["rate_hz"])
    walks = [dict(w) for w in base.get("walks", [])]
    walks += [{**w, "episode": int(w["episode"]) + offset, "split": "train"} for w in added.get("walks", [])]
    episodes = {s: np.unique(frames[s]["episode"].to_numpy()).tolist() if len(frames[s]) else [] for s in SPLITS}
    splits = {s: split_entry([int(e) for e in episodes[s]], frames[s], rate) for s in SPLITS}
    manifest = {k: v for k, v in base.items() if k not in ("files", "schema_hash", "gait")}
    manifest.update(
        key=key,
        code_version=code_version(),
        hash=content_hash(frames),
        splits=splits,
        walks=walks,
        falls=falls_entry(walks),
        aggregate={
            "base": _provenance(base),
            "added": {**_provenance(added), "episode_offset": offset, "into": "train"},
        },
    )
    return manifest


def _provenance(manifest: dict) -> dict:
    gait = manifest.get("gait") or {"controller": manifest["config"].get("controller", "blind")}
    return {"key": manifest["key"], "hash": manifest["hash"], "seed": manifest["seed"], "gait": gait}
