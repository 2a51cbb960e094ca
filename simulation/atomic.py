"""Write a folder whole or not at all: into a staging folder beside it, renamed into place at the end.

An interrupted or failed write never leaves a folder that looks complete: the staging folder
(``.<name>.partial-*``) is removed and the target is as it was. Dataset folders and run folders are
written this way.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from . import outputs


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
    marker is written into the staging folder last, and an earlier folder at ``target`` is moved
    aside, replaced, and removed at the end; if the rename fails, the earlier folder is put back.
    """
    target = Path(target)
    if kind is not None:
        outputs.claim(target, kind, what)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    old = None
    try:
        yield staging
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
        if old is not None:
            shutil.rmtree(old.parent, ignore_errors=True)
