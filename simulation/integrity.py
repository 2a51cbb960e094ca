"""What a dataset's manifest records so that a folder can be checked, not trusted, each time it is read.

``files``: the sha256 of every parquet file, taken when it was written (hashing 150 MB takes about
0.12 s here, so it is done on every load). ``schema_hash``: one sha256 per entry of the manifest --
the feature schema (names, groups, units), labels, meta columns, the config, the cache key, the
splits, the falls, the walks, the physical constants, the file checksums -- so that an edited
manifest (a renamed feature, a changed group, a removed or added entry) is caught and named. The
content ``hash`` over column values stays the dataset's identity.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from .errors import DatasetError

#: The manifest entry that holds the digests of all the others.
SCHEMA_HASH = "schema_hash"


def file_sha256(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def part_digest(value) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()


def schema_hash(manifest: dict) -> dict[str, str]:
    """A digest per entry of a manifest, every entry but this one (recorded at write time)."""
    from .jsonio import finite

    document = finite(manifest)  # as it reads back from the file: tuples as lists, no NaN
    return {part: part_digest(value) for part, value in sorted(document.items()) if part != SCHEMA_HASH}


def check_schema(folder: Path, manifest: dict) -> None:
    """``DatasetError`` naming the parts of the manifest that changed since it was written."""
    recorded = manifest.get("schema_hash")
    if recorded is None:
        return  # a folder written before schema hashes: its columns are still checked by the reader
    if not isinstance(recorded, dict):
        raise DatasetError(
            f"{folder}/manifest.json: schema_hash is malformed; remove the folder or run `bench cache clear`"
        )
    now = schema_hash(manifest)
    changed = sorted(part for part in set(now) | set(recorded) if recorded.get(part) != now.get(part))
    if changed:
        raise DatasetError(
            f"{folder}/manifest.json was changed after it was written ({', '.join(changed)} "
            f"differ from the recorded schema_hash); remove the folder or run `bench cache clear`"
        )


def check_files(folder: Path, files: dict, expected: tuple[str, ...]) -> None:
    """``DatasetError`` naming the first file that is missing or whose sha256 is not the recorded one.

    ``files`` must list exactly the ``expected`` file names: a manifest whose list was emptied or
    cut short would otherwise leave files unchecked."""
    if (
        not isinstance(files, dict)
        or set(files) != set(expected)
        or not all(isinstance(digest, str) for digest in files.values())
    ):
        raise DatasetError(
            f"{folder}/manifest.json: files must give a sha256 for each of {', '.join(expected)}; "
            f"remove the folder or run `bench cache clear`"
        )
    for name, digest in files.items():
        path = folder / name
        if Path(name).name != name or not path.is_file():
            raise DatasetError(f"{path} is missing; remove the folder or run `bench cache clear`")
        if file_sha256(path) != digest:
            raise DatasetError(
                f"{path} does not match the checksum recorded in its manifest (changed or "
                f"corrupt); remove the folder or run `bench cache clear`"
            )


def check_columns(folder: Path, manifest: dict, columns: list[str], split: str) -> None:
    """The manifest's feature, label and meta names against one split's parquet columns (names, and
    the features' order). Label columns are those of ``labels`` and, from format 2, of every source in
    ``label_columns``; meta columns those of ``meta`` (format 1 lists only those it wrote)."""
    names = [f.get("name") if isinstance(f, dict) else f for f in manifest.get("features", [])]
    others = [lab.get("name") if isinstance(lab, dict) else lab for lab in manifest.get("labels", [])]
    sources = manifest.get("label_columns")
    if isinstance(sources, dict):
        others += [c for source in sources.values() if isinstance(source, dict) for c in source.values()]
    meta = manifest.get("meta")
    if isinstance(meta, list):
        others += meta
    present = set(columns)
    missing = [n for n in names + others if n not in present]
    if missing:
        raise DatasetError(
            f"{folder}/manifest.json names column(s) {', '.join(map(str, missing[:5]))} that "
            f"{split}.parquet does not have; remove the folder or run `bench cache clear`"
        )
    in_file = [c for c in columns if c in set(names)]
    if in_file != names:
        raise DatasetError(f"{folder}/manifest.json lists the features in another order than {split}.parquet")


def check_groups(folder: Path, manifest: dict) -> None:
    """For a folder without ``schema_hash``: its features' groups and units against the schema the
    simulator gives for its config, where the names agree (a schema from other code is left alone)."""
    from .sensors import feature_schema

    sim = manifest["config"].get("sim", {}) if isinstance(manifest["config"], dict) else {}
    try:
        expected = feature_schema(int(sim["body"]["n_sole_vertices"]), int(sim["sensors"]["force_block"]))
    except (KeyError, TypeError, ValueError):
        return
    if [f["name"] for f in expected] != [f["name"] for f in manifest["features"]]:
        return
    for want, have in zip(expected, manifest["features"]):
        for key in ("group", "unit"):
            if have.get(key) != want[key]:
                raise DatasetError(
                    f"{folder}/manifest.json: feature {want['name']} has {key} {have.get(key)!r}; "
                    f"the simulator writes {want[key]!r} (an edited manifest?)"
                )
