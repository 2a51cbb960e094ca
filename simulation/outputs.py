"""Output folders: can a location be written, and may walkbench replace what is already there?

Every command checks its output locations before it starts work, so an impossible ``--out`` fails
in a second instead of after an hour of simulation or training. walkbench replaces, writes into
or deletes from a folder only what it can show it wrote: every folder it writes holds a marker
(``.walkbench.json``) naming its kind and recording each file walkbench wrote there, by its path
and the sha256 of its content. A file is walkbench's only while it is recorded and its content
still has the recorded digest; a folder is walkbench's when every file in it is (a subfolder
with a marker of its own answers for itself: a ``bench walk`` folder inside a run folder, a
suite's cells). Names never decide: a user's ``my_plot.png`` beside a run's figures is the
user's, and so is a copied marker's folder, whose files the copied record does not describe.
Links are never followed: a link anywhere in a folder is not walkbench's, and walkbench writes
a file by renaming a new one into place (``replace.new_file``), never through a link.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import stat
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from . import jsonio
from .errors import ConfigError
from .integrity import file_sha256
from .replace import TEMP_PREFIX

MARKER = ".walkbench.json"  # written by walkbench into every folder it owns
PROBE_PREFIX = ".walkbench-probe-"  # a moment's file that tests whether a folder can be written
NAME_MAX = 255  # bytes in one file name, on Linux's file systems


#: The marker's format: 2 records every file by its digest (1, by name patterns, is not trusted).
FORMAT = 2
#: The prefix of the staging folders ``atomic.atomic_folder`` makes beside a target (``.NAME.partial-*``).
PARTIAL = ".partial-"
#: The kind in a staging folder's marker until the folder is finished.
PARTIAL_KIND = "partial"


@dataclass(frozen=True)
class FolderKind:
    """A kind of folder walkbench writes, and what it writes there (for the docs and messages)."""

    name: str  # the kind recorded in the marker: "run", "suite", ...
    entries: tuple[str, ...]  # what it writes; ownership is by the marker's record, never these names


#: ``bench walk``'s folder: the estimates, how the walk went, the GIF and, where ffmpeg is installed, an MP4.
WALK = FolderKind("walk", ("estimates.parquet", "walk.json", "walk.gif", "walk.mp4"))
#: A run folder; ``bench walk``'s default folders (``walk-*``) sit inside it with markers of their own.
RUN = FolderKind("run", ("metrics.json", "predictions.parquet", "model/", "*.png", "eval-*.json"))
#: A suite's cell, ``cells/KEY``: its record and its run folder (``run/``, a marker of its own).
CELL = FolderKind("cell", ("cell.json",))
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
)
FIGURES = FolderKind("figures", ("features.png", "walker.png", "walk.gif"))  # ``bench data show``
DATASET = FolderKind("dataset", ("manifest.json", "train.parquet", "val.parquet", "test.parquet", "figures/"))
#: A generation's kept walks (``walkbench.simulation.walks``), one file a walk as it finishes.
WALKS = FolderKind("walks", ("walk-*.npz",))
KINDS = {kind.name: kind for kind in (WALK, RUN, CELL, SUITE, FIGURES, DATASET, WALKS)}


def check_location(path: str | os.PathLike, what: str = "--out") -> Path:
    """Raise ``ConfigError`` unless a folder at ``path`` exists or can be made, and can be written into.

    Nothing is created: the nearest existing ancestor must be a folder (not a file) in which a probe
    file can be created and removed again.
    """
    path = Path(path).expanduser().absolute()
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{what} {path} is a file, not a folder")
    if path.is_symlink():
        raise ConfigError(f"{what} {path} is a link: walkbench writes no folder through a link; give the folder itself")
    # The staging folder beside it is named ".NAME.partial-XXXXXXXX": it must fit the file system's limit.
    longest = len(f".{path.name}{PARTIAL}XXXXXXXX".encode())
    if longest > NAME_MAX:
        raise ConfigError(
            f"{what} {path}: the name is too long ({len(path.name.encode())} bytes; at most "
            f"{NAME_MAX - longest + len(path.name.encode())} leave room for its staging folder)"
        )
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


def _lstat(path: Path) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except OSError:
        return None


def _ours(name: str) -> bool:
    """The marker, and the moment's files of walkbench's writers (another process may be writing)."""
    return name == MARKER or name.startswith((PROBE_PREFIX, TEMP_PREFIX))


def read_record(folder: str | os.PathLike) -> dict | None:
    """The marker of ``folder`` as ``{"kind": ..., "files": {path: sha256}}``, or None where it is
    missing, unreadable, a link, of an older format or not walkbench's shape."""
    path = Path(folder) / MARKER
    info = _lstat(path)
    if info is None or not stat.S_ISREG(info.st_mode):
        return None
    try:
        marker = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None
    if not isinstance(marker, dict) or marker.get("format") != FORMAT or not isinstance(marker.get("kind"), str):
        return None
    files = marker.get("files")
    if not isinstance(files, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in files.items()):
        return None
    return {"kind": marker["kind"], "files": files}


def _walk(folder: Path, relative: str = "") -> Iterable[tuple[str, Path, os.stat_result]]:
    """Every entry under ``folder`` (never through a link), as (path relative to it, path, lstat),
    a folder before its content; subfolders that carry a marker are yielded but not entered."""
    try:
        children = sorted(folder.iterdir())
    except OSError:
        return
    for child in children:
        info = _lstat(child)
        if info is None:
            continue
        name = f"{relative}{child.name}"
        yield name, child, info
        if stat.S_ISDIR(info.st_mode) and not (child / MARKER).exists():
            yield from _walk(child, f"{name}/")


def _files(folder: Path) -> dict[str, str]:
    """The digest of every regular file under ``folder`` but the marker's own and the moment's
    files, outside subfolders with a marker of their own."""
    return {
        name: file_sha256(path)
        for name, path, info in _walk(folder)
        if stat.S_ISREG(info.st_mode) and not _ours(path.name)
    }


def foreign_entries(folder: str | os.PathLike, kind: FolderKind | None = None) -> list[str]:
    """The entries of ``folder`` that are not walkbench's, by their paths inside it: every file its
    marker does not record with that content, every link and special file, every subfolder with a
    marker of its own that is not walkbench's whole. Without a marker (or with another ``kind``'s),
    every file is foreign. ``[]`` for a missing folder."""
    folder = Path(folder)
    if _lstat(folder) is None:
        return []
    record = read_record(folder)
    files = record["files"] if record is not None and (kind is None or record["kind"] == kind.name) else {}
    foreign = []
    for name, path, info in _walk(folder):
        if _ours(path.name):
            continue
        if stat.S_ISDIR(info.st_mode):
            if (path / MARKER).exists() and not is_partial(path):
                foreign += [f"{name}/{inner}" for inner in foreign_entries(path)]
            continue
        if not stat.S_ISREG(info.st_mode) or files.get(name) != file_sha256(path):
            foreign.append(name)
    return foreign


def owned(folder: str | os.PathLike, kind: FolderKind) -> bool:
    """Whether walkbench may replace or write into ``folder`` as a folder of ``kind``: missing, empty
    (folders and the moment's files only), or marked as ``kind`` with every file in it walkbench's."""
    folder = Path(folder)
    info = _lstat(folder)
    if info is None:
        return True
    if not stat.S_ISDIR(info.st_mode):
        return False
    record = read_record(folder)
    if record is None:
        has_files = any(not _ours(p.name) and not stat.S_ISDIR(i.st_mode) for _, p, i in _walk(folder))
        return not has_files and not (folder / MARKER).exists()
    return record["kind"] == kind.name and not foreign_entries(folder, kind)


def claim(path: str | os.PathLike, kind: FolderKind, what: str = "--out") -> Path:
    """Check that ``path`` can be written and is missing, empty or a walkbench folder of ``kind``."""
    path = check_location(path, what)
    if not owned(path, kind):
        raise ConfigError(
            f"{what} {path} holds something other than a {kind.name} folder written by walkbench "
            f"({_why(path, kind)}); choose another folder or empty it"
        )
    return path


def _why(path: Path, kind: FolderKind) -> str:
    record = read_record(path)
    if record is None:
        return "it has no record of what walkbench wrote there" + (
            " (an older walkbench's marker)" if (path / MARKER).exists() else ""
        )
    if record["kind"] != kind.name:
        return f"it is a {record['kind']} folder"
    foreign = foreign_entries(path, kind)
    return f"it holds {', '.join(foreign[:3])}{' ...' if len(foreign) > 3 else ''}, not written by walkbench"


def write_marker(folder: str | os.PathLike, kind: FolderKind) -> None:
    """Mark ``folder`` as a walkbench folder of ``kind``, recording every file now in it as
    walkbench's (call it where walkbench wrote everything there, as in a staging folder)."""
    folder = Path(folder)
    _write_record(folder, kind, _files(folder))


def _write_record(folder: Path, kind: FolderKind, files: dict[str, str]) -> None:
    # Atomically, and never through a link: a torn marker is never read.
    jsonio.write(folder / MARKER, {"kind": kind.name, "written_by": "walkbench", "format": FORMAT, "files": files})


def start(folder: str | os.PathLike, kind: FolderKind, what: str = "--out") -> Path:
    """Claim ``folder`` and make it a marked folder of ``kind`` that walkbench will write into file
    by file (``record``), keeping the record of what is there already."""
    folder = claim(folder, kind, what)
    folder.mkdir(parents=True, exist_ok=True)
    record = read_record(folder)
    _write_record(folder, kind, record["files"] if record is not None else {})
    return folder


def may_write(folder: str | os.PathLike, name: str) -> bool:
    """Whether walkbench may write ``folder / name``: missing, or a file walkbench wrote and nobody
    changed since; never through a link (any folder on the way, or the file itself)."""
    folder = Path(folder)
    record = read_record(folder)
    if record is None:
        return False
    path = folder
    for part in Path(name).parts[:-1]:
        path = path / part
        info = _lstat(path)
        if info is None:
            return True
        if not stat.S_ISDIR(info.st_mode):
            return False
    info = _lstat(folder / name)
    if info is None:
        return True
    return stat.S_ISREG(info.st_mode) and record["files"].get(Path(name).as_posix()) == file_sha256(folder / name)


def record(folder: str | os.PathLike, kind: FolderKind, *paths: str | os.PathLike) -> None:
    """Add the files ``paths`` (inside ``folder``) that walkbench has just written to its marker."""
    folder = Path(folder)
    current = read_record(folder)
    files = dict(current["files"]) if current is not None else {}
    for path in paths:
        path = Path(path)
        name = (path.relative_to(folder) if path.is_relative_to(folder) else path).as_posix()
        target = folder / name
        info = _lstat(target)
        if info is None:
            files.pop(name, None)
        elif stat.S_ISREG(info.st_mode):
            files[name] = file_sha256(target)
    _write_record(folder, kind, files)


def remove(folder: str | os.PathLike) -> list[str]:
    """Delete what walkbench wrote in ``folder`` (each file whose content still has its recorded
    digest; subfolders with markers of their own the same way; then the folders left empty) and
    return what it left, by path inside ``folder``: ``[]`` when the folder is gone."""
    folder = Path(folder)
    info = _lstat(folder)
    if info is None:
        return []
    if not stat.S_ISDIR(info.st_mode):
        return ["."]
    record = read_record(folder)
    files = record["files"] if record is not None else {}
    left: list[str] = []
    for name, path, entry in reversed(list(_walk(folder))):  # content before its folder
        if stat.S_ISDIR(entry.st_mode):
            if is_partial(path):
                shutil.rmtree(path, ignore_errors=True)  # rmtree removes a link, never what it points at
            elif (path / MARKER).exists():
                left += [f"{name}/{inner}" for inner in remove(path)]
            else:
                _rmdir_if_empty(path)
        elif _ours(path.name) and path.name != MARKER:
            if path.name.startswith(PROBE_PREFIX):
                continue  # another process's probe: gone in a moment
            os.unlink(path)
        elif path.name == MARKER:
            continue
        elif stat.S_ISREG(entry.st_mode) and files.get(name) == file_sha256(path):
            os.unlink(path)
        else:
            left.append(name)
    if not left:
        (folder / MARKER).unlink(missing_ok=True)
        _rmdir_if_empty(folder)
    return left


def mark_partial(staging: str | os.PathLike) -> None:
    """Mark a staging folder walkbench has just made (``atomic.atomic_folder``) as its scratch: what it
    holds is walkbench's work in progress, the process that writes it named."""
    jsonio.write(
        Path(staging) / MARKER,
        {
            "kind": PARTIAL_KIND,
            "written_by": "walkbench",
            "format": FORMAT,
            "files": {},
            "pid": os.getpid(),
            "host": socket.gethostname(),
        },
    )


def is_partial(folder: Path) -> bool:
    """Whether ``folder`` is a staging folder walkbench made: its name (``.NAME.partial-*``) and its marker."""
    if not (folder.name.startswith(".") and PARTIAL in folder.name) or folder.is_symlink():
        return False
    record = read_record(folder)
    return record is not None and record["kind"] == PARTIAL_KIND


def _writer_alive(folder: Path) -> bool:
    try:
        marker = json.loads((folder / MARKER).read_text())
        pid, host = int(marker["pid"]), marker["host"]
    except (OSError, ValueError, KeyError, TypeError, json.JSONDecodeError):
        return False
    if host != socket.gethostname():
        return True  # another machine's process (a shared disk): it cannot be asked, so it is left
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_partials(target: str | os.PathLike) -> list[Path]:
    """Remove the staging folders of ``target`` (``.NAME.partial-*`` beside it) whose writer is gone
    (a process killed before it could clean up); the ones removed."""
    target = Path(target)
    removed: list[Path] = []
    if not target.parent.is_dir():
        return removed
    for folder in target.parent.glob(f".{target.name}{PARTIAL}*"):
        if is_partial(folder) and not _writer_alive(folder):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def _rmdir_if_empty(path: Path) -> None:
    with contextlib.suppress(OSError):  # not empty: something walkbench did not write is in it
        path.rmdir()
