"""Where generated datasets live when no ``--out`` is given."""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "WALKBENCH_CACHE"


def cache_root() -> Path:
    """``$WALKBENCH_CACHE``, else ``$XDG_CACHE_HOME/walkbench``, else ``~/.cache/walkbench``."""
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "walkbench"


def dataset_cache() -> Path:
    return cache_root() / "datasets"


def walks_cache() -> Path:
    """Finished walks of generations not yet complete, one folder a config key (and its lock file)."""
    return cache_root() / "walks"


def entries() -> list[dict]:
    """Every cached folder under the cache root: its kind, key, size in bytes, path, and whether
    walkbench wrote it (``ours``). Links are never followed: a linked folder is listed as not ours."""
    root = cache_root()
    rows: list[dict] = []
    if not root.is_dir():
        return rows
    for kind_dir in sorted(p for p in root.iterdir() if p.is_dir() or p.is_symlink()):
        linked_kind = kind_dir.is_symlink()
        children = [] if linked_kind else sorted(p for p in kind_dir.iterdir() if p.is_dir() or p.is_symlink())
        for entry in [kind_dir] if linked_kind else children:
            linked = entry.is_symlink()
            size = (
                0 if linked else sum(f.stat().st_size for f in entry.rglob("*") if f.is_file() and not f.is_symlink())
            )
            rows.append(
                {
                    "kind": kind_dir.name,
                    "key": entry.name,
                    "bytes": size,
                    "path": str(entry),
                    "ours": not linked and _written_by_walkbench(entry, kind_dir.name),
                    "about": "" if linked else describe(entry, kind_dir.name),
                }
            )
    return rows


def describe(folder: Path, kind: str) -> str:
    """A few words on a cached folder: a dataset's profile and walks, a generation left partial, a
    run's or a suite's profile ("" where its files do not say)."""
    import json

    def read(name: str) -> dict:
        try:
            document = json.loads((folder / name).read_text())
        except (OSError, UnicodeDecodeError, ValueError, RecursionError):
            return {}
        return document if isinstance(document, dict) else {}

    if kind == "datasets":
        return _describe_dataset(read("manifest.json"))
    if kind == "walks":
        kept = len(list(folder.glob("walk-*.npz")))
        return f"partial generation: {kept} walk(s) kept (the same command resumes it)"
    if kind == "runs":
        spec = read("metrics.json").get("spec")
        return f"run, profile {spec.get('profile')}" if isinstance(spec, dict) else "no metrics.json: not finished"
    if kind == "suites":
        suite_profile = read("suite.json").get("profile")
        return f"suite, profile {suite_profile}" if suite_profile else "no suite.json: not finished"
    return ""


def _describe_dataset(manifest: dict) -> str:
    """A dataset's profile and walks, the model that walked them and the walks an aggregate added."""
    config = manifest.get("config")
    if not isinstance(config, dict):
        return "no manifest: partial or not a dataset"
    from .config import PROFILES

    shape = {"episodes": config.get("episodes"), "seconds": config.get("seconds")}
    name = next((key for key, values in PROFILES.items() if values == shape), "custom")
    text = f"dataset, profile {name}, {shape['episodes']} walks of {shape['seconds']} s"
    gait = manifest.get("gait")
    if isinstance(gait, dict):
        text += f", walked by the estimate of its {gait.get('estimator')} run"
    walks, aggregate = manifest.get("walks"), manifest.get("aggregate")
    if isinstance(aggregate, dict) and isinstance(walks, list) and isinstance(shape["episodes"], int):
        text += f", {len(walks) - shape['episodes']} more walks in its train split (an aggregate)"
    return text


def _written_by_walkbench(folder: Path, kind: str) -> bool:
    """Whether every file in ``folder`` is one walkbench recorded writing there (``outputs``): a
    dataset, a run, a suite, a generation's kept walks. A copied marker, a ``manifest.json`` or
    files named like walkbench's make nothing walkbench's."""
    from . import outputs

    record = outputs.read_record(folder)
    return record is not None and record["kind"] in outputs.KINDS and not outputs.foreign_entries(folder)


def clear(kind: str | None = None) -> tuple[int, list[str]]:
    """Remove the cached folders walkbench wrote (all, or one kind); never a folder it did not write,
    nor anything behind a link. Returns how many were removed and the paths left alone."""
    from . import outputs

    removed, left = 0, []
    for row in entries():
        if kind is not None and row["kind"] != kind:
            continue
        if row["ours"]:
            kept = outputs.remove(row["path"])  # checked again file by file: it may have changed
            if kept:
                left.append(row["path"])
            else:
                removed += 1
        else:
            left.append(row["path"])
    return removed, left
