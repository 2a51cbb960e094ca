"""Output folders: can a location be written, and may walkbench replace what is already there?

Every command checks its output locations before it starts work, so an impossible ``--out`` fails
in a second instead of after an hour of simulation or training. walkbench replaces or writes into
an existing folder only when it wrote that folder itself: such a folder holds a marker file naming
its kind, and nothing besides the entries that kind writes. Anything else is the user's and is
left alone.
"""

from __future__ import annotations

import fnmatch
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from . import jsonio
from .errors import ConfigError

MARKER = ".walkbench.json"  # written by walkbench into every folder it owns
PROBE_PREFIX = ".walkbench-probe-"  # a moment's file that tests whether a folder can be written


@dataclass(frozen=True)
class FolderKind:
    """A kind of folder walkbench writes, and what it may hold."""

    name: str  # the kind recorded in the marker: "run", "suite", ...
    entries: tuple[str, ...]  # glob patterns of the entries it writes; a trailing "/" is a folder
    document: str | None = None  # the file that identifies a folder of this kind written before markers existed
    document_keys: tuple[str, ...] = ()  # keys that file always has
    partial_document: str | None = None  # a glob of files that identify such a folder left unfinished
    partial_keys: tuple[str, ...] = ()  # keys those files always have
    #: (glob, kind): subfolders that are walkbench folders of another kind, each with that kind's
    #: marker (a folder of the same name without it is the user's)
    nested: tuple[tuple[str, FolderKind], ...] = ()


#: ``bench walk``'s folder: the estimates, the GIF and, where ffmpeg is installed, an MP4.
WALK = FolderKind("walk", ("estimates.parquet", "walk.gif", "walk.mp4"))
RUN = FolderKind(
    "run",
    ("metrics.json", "predictions.parquet", "model/", "*.png", "eval-*.json"),
    "metrics.json",
    ("spec", "estimator", "trials", "test"),
    nested=(("walk-*", WALK),),  # bench walk's default folders
)
SUITE = FolderKind(
    "suite",
    (
        "suite.json",
        "results.parquet",
        "shifts.parquet",
        "cells/",
        "report.md",
        "report.html",
        "figures/",
        ".report-inputs",
        "numerics.json",
    ),
    "suite.json",
    ("suite", "profile", "cells", "dataset_hash"),  # numerics.json: a regress run's
    "cells/*/cell.json",
    ("name", "spec", "status"),
)  # a suite interrupted before its suite.json
FIGURES = FolderKind("figures", ("features.png", "walker.png", "walk.gif"))  # ``bench data show``


def check_location(path: str | os.PathLike, what: str = "--out") -> Path:
    """Raise ``ConfigError`` unless a folder at ``path`` exists or can be made, and can be written into.

    Nothing is created: the nearest existing ancestor must be a folder (not a file) in which a probe
    file can be created and removed again.
    """
    path = Path(path).expanduser().absolute()
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{what} {path} is a file, not a folder")
    ancestor = path
    while not ancestor.exists():
        if ancestor.is_symlink():
            raise ConfigError(f"{what} {path}: {ancestor} is a broken link")
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(f"{what} {path} cannot be made: {ancestor} is a file, not a folder")
    try:
        handle, probe = tempfile.mkstemp(prefix=PROBE_PREFIX, dir=ancestor)
        os.close(handle)
        os.unlink(probe)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ConfigError(f"{what} {path} cannot be written: {ancestor}: {reason}") from None
    return path


def _matches(entry: Path, patterns: tuple[str, ...]) -> bool:
    for pattern in patterns:
        is_folder = pattern.endswith("/")
        if (
            fnmatch.fnmatchcase(entry.name, pattern.rstrip("/"))
            and entry.is_dir() == is_folder
            and not entry.is_symlink()
        ):
            return True
    return False


def _written_by_kind(entry: Path, kind: FolderKind) -> bool:
    """Whether ``entry`` is one that ``kind`` writes: a name it writes, or a subfolder of a nested
    kind that carries that kind's marker and holds only what it writes."""
    if _matches(entry, kind.entries):
        return True
    return any(
        fnmatch.fnmatchcase(entry.name, pattern)
        and entry.is_dir()
        and not entry.is_symlink()
        and _marker_kind(entry) == sub.name
        and owned(entry, sub)
        for pattern, sub in kind.nested
    )


def _marker_kind(folder: Path) -> str | None:
    try:
        marker = json.loads((folder / MARKER).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return marker.get("kind") if isinstance(marker, dict) else None


def _legacy_document(folder: Path, kind: FolderKind) -> bool:
    """Whether ``folder`` holds the identifying document of ``kind``, as walkbench wrote it before
    markers: the finished folder's document, or one of an unfinished folder's partial documents."""
    if kind.document is not None and _has_keys(folder / kind.document, kind.document_keys):
        return True
    if kind.partial_document is not None:
        return any(_has_keys(path, kind.partial_keys) for path in folder.glob(kind.partial_document))
    return False


def _has_keys(path: Path, keys: tuple[str, ...]) -> bool:
    try:
        document = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(document, dict) and all(k in document for k in keys)


def owned(folder: str | os.PathLike, kind: FolderKind) -> bool:
    """Whether walkbench may replace or write into ``folder`` as a folder of ``kind``.

    True for a missing or empty folder, and for one whose every entry is one that ``kind`` writes and
    that carries the marker of ``kind`` (or, written before markers existed, that kind's document).
    """
    folder = Path(folder)
    if not folder.exists():
        return True
    if not folder.is_dir() or folder.is_symlink():
        return False
    entries = [p for p in folder.iterdir() if not _ours(p.name)]
    if not entries and not (folder / MARKER).exists():
        return True
    if not all(_written_by_kind(p, kind) for p in entries):
        return False
    if (folder / MARKER).exists():
        return _marker_kind(folder) == kind.name
    return _legacy_document(folder, kind)


def foreign_entries(folder: Path, kind: FolderKind) -> list[str]:
    """The entries of ``folder`` that ``kind`` does not write (for the error message)."""
    return sorted(p.name for p in folder.iterdir() if not _ours(p.name) and not _written_by_kind(p, kind))


def _ours(name: str) -> bool:
    """The marker, and the moment's files of this module (another process may be checking the folder)."""
    return name == MARKER or name.startswith((PROBE_PREFIX, jsonio.TEMP_PREFIX, f"{MARKER}.tmp-"))


def claim(path: str | os.PathLike, kind: FolderKind, what: str = "--out") -> Path:
    """Check that ``path`` can be written and is missing, empty or a walkbench folder of ``kind``."""
    path = check_location(path, what)
    if not owned(path, kind):
        foreign = foreign_entries(path, kind)
        detail = (
            f"it holds {', '.join(foreign[:3])}{' ...' if len(foreign) > 3 else ''}"
            if foreign
            else f"it has no walkbench {kind.name} marker"
        )
        raise ConfigError(
            f"{what} {path} holds something other than a {kind.name} folder written by walkbench "
            f"({detail}); choose another folder or empty it"
        )
    return path


def write_marker(folder: str | os.PathLike, kind: FolderKind) -> None:
    """Mark ``folder`` as a walkbench folder of ``kind`` (atomically: a torn marker is never read)."""
    jsonio.write(Path(folder) / MARKER, {"kind": kind.name, "written_by": "walkbench"})
