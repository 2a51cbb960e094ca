"""Write a folder whole or not at all: into a staging folder beside it, renamed into place at the end.

An interrupted or failed write never leaves a folder that looks complete: the staging folder
(``.<name>.partial-*``) is removed and the target is as it was. Dataset folders and run folders are
written this way. A folder it replaces loses only what walkbench wrote there: the folders with
markers of their own inside it (``bench walk``'s) and anything that is not walkbench's (a file
the user put there while the work ran) move into the new folder; what cannot (its name is taken)
stays in a ``NAME.kept-N`` folder beside it, and a line on stderr says so.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from . import outputs
from .replace import umask


@contextlib.contextmanager
def atomic_folder(
    target: str | os.PathLike, *, kind: outputs.FolderKind | None = None, what: str = "--out"
) -> Iterator[Path]:
    """Yield an empty staging folder beside ``target``; on a clean exit, rename it to ``target``.

    Without ``kind`` the rename replaces a missing or empty folder only: a full one (another
    process got there first) makes it raise the ``OSError`` of the rename (``ENOTEMPTY`` or
    ``EEXIST``), after the staging folder is removed, so that the caller can decide (reuse it).

    With ``kind`` the folder is one walkbench owns as a folder of that kind: ``target`` is claimed
    (``outputs.claim``, checked again now: it may have changed while the work ran), the kind's
    marker is written into the staging folder last (recording every file in it), and an earlier
    folder at ``target`` is moved aside, replaced, and emptied of what walkbench wrote at the end
    (see the module's docstring); if the rename fails, the earlier folder is put back.
    """
    target = Path(target)
    if kind is not None:
        outputs.claim(target, kind, what)
    target.parent.mkdir(parents=True, exist_ok=True)
    outputs.clean_partials(target)  # an earlier writer's, killed before it could remove its own
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}{outputs.PARTIAL}", dir=target.parent))
    os.chmod(staging, 0o777 & ~umask())  # mkdtemp's 0700, as an ordinary mkdir would make it: colleagues may read it
    outputs.mark_partial(staging)
    old = None
    try:
        yield staging
        if kind is None and outputs.is_partial(staging):
            (staging / outputs.MARKER).unlink()  # the caller wrote no marker of its own
        if kind is not None:
            outputs.write_marker(staging, kind)  # last: a folder without it is never taken for one of kind
            if target.is_dir() and any(target.iterdir()):
                old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent)) / kind.name
                os.replace(target, old)
        os.replace(staging, target)  # without an earlier folder moved aside: never replaces a full one
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        if old is not None and old.is_dir() and not target.exists():
            os.replace(old, target)  # put the earlier folder back
        raise
    finally:
        if old is not None and target.is_dir():
            _carry_over(old, target)
        elif old is not None and old.is_dir():
            _keep(old, target)


def _carry_over(old: Path, new: Path) -> None:
    """Empty ``old`` (the folder ``new`` replaced) of what walkbench wrote; move the rest into ``new``."""
    for child in sorted(old.iterdir()):
        if (
            child.name != outputs.MARKER
            and child.is_dir()
            and not child.is_symlink()
            and (child / outputs.MARKER).exists()
        ):
            _move(child, new / child.name)  # a folder of its own kind (a walk): kept, never removed
    foreign = sorted(outputs.remove(old))
    for name in foreign:
        _move(old / name, new / name)
    moved = [name for name in foreign if not os.path.lexists(old / name)]
    if moved:
        print(
            f"walkbench: left {', '.join(moved[:3])}{' ...' if len(moved) > 3 else ''} in {new}: not walkbench's",
            file=sys.stderr,
        )
    if not outputs.remove(old):
        with contextlib.suppress(OSError):
            old.parent.rmdir()
        return
    _keep(old, new)


def _move(source: Path, destination: Path) -> None:
    """Rename ``source`` to ``destination`` where that name is free and no link is on its way."""
    if os.path.lexists(destination) or not source.parent.exists():
        return
    parent = destination.parent
    if parent.is_symlink() or (parent.exists() and not parent.is_dir()):
        return
    parent.mkdir(parents=True, exist_ok=True)
    with contextlib.suppress(OSError):
        os.replace(source, destination)


def _keep(old: Path, target: Path) -> None:
    n = 1
    while os.path.lexists(target.parent / f"{target.name}.kept-{n}"):
        n += 1
    kept = target.parent / f"{target.name}.kept-{n}"
    os.replace(old, kept)
    with contextlib.suppress(OSError):
        old.parent.rmdir()
    print(f"walkbench: {kept} keeps what was not walkbench's in the folder {target} replaced", file=sys.stderr)
