"""What identifies a plugin's code for the cache: its whole distribution, not one source file.

A cached cell is reused only when its code version matches, so the version of a plugin must move
when any file of the plugin changes (a helper module, a data file), or when it is reinstalled at
another version. The digest covers the distribution's name and version and the files its RECORD
lists, found from the plugin's entry point (or from the module's top-level package when no entry
point names the class), and always the files of that top-level package as they are on disk: an
editable install's RECORD lists only a path hook, not the code.
"""

from __future__ import annotations

import hashlib
import importlib
from importlib import metadata
from pathlib import Path

from walkbench.estimators import registry

#: RECORD entries that say where or how it was installed, not what: left out of the digest.
INSTALL_RECORDS = {"RECORD", "INSTALLER", "REQUESTED", "direct_url.json"}


def _distribution(cls) -> metadata.Distribution | None:
    declared = registry.plugin_of(cls)
    if declared is not None and declared.dist is not None:
        return declared.dist
    top = cls.__module__.split(".")[0]
    names = metadata.packages_distributions().get(top, [])
    if len(names) == 1:
        try:
            return metadata.distribution(names[0])
        except metadata.PackageNotFoundError:
            return None
    return None


def _is_code_file(path: Path) -> bool:
    return "__pycache__" not in path.parts and path.suffix != ".pyc"


def _package_files(cls) -> list[tuple[str, Path]]:
    """The files of the class's top-level package folder (or its single module file), each with
    its name relative to that folder."""
    top = importlib.import_module(cls.__module__.split(".")[0])
    folders = [Path(p) for p in getattr(top, "__path__", [])]
    if folders:
        return sorted(
            (str(f.relative_to(folder)), f)
            for folder in folders
            for f in folder.rglob("*")
            if f.is_file() and _is_code_file(f.relative_to(folder))
        )
    source = getattr(top, "__file__", None)
    return [(Path(source).name, Path(source))] if source else []


def plugin_digest(cls) -> str:
    """A digest of the distribution behind ``cls`` (name, version, files) and its package's files."""
    digest = hashlib.sha256()
    dist = _distribution(cls)
    if dist is not None:
        digest.update(f"{dist.metadata['Name']}=={dist.version}\n".encode())
        for record in sorted(dist.files or [], key=str):
            if record.name in INSTALL_RECORDS or not _is_code_file(Path(str(record))):
                continue
            located = Path(str(dist.locate_file(record)))
            if located.is_file():
                digest.update(f"{record}\n".encode())
                digest.update(located.read_bytes())
    for name, path in _package_files(cls):
        digest.update(f"{name}\n".encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]
