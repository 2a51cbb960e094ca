"""One generation of a dataset config at a time: an advisory file lock (``fcntl.flock``).

Two ``bench data generate`` of the same config share the kept walks and the target folder; the
second waits for the first, then reuses what it wrote. The lock file is never removed (removing it
while another process waits on it would let a third one in beside the second); the operating
system releases the lock when its holder exits, however it exits.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path


@contextlib.contextmanager
def exclusive(path: Path, on_wait=None):
    """Hold an exclusive lock on ``path`` for the ``with`` block; ``on_wait()`` is called if it must wait."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if on_wait is not None:
                on_wait()
            fcntl.flock(handle, fcntl.LOCK_EX)
        yield
    finally:
        os.close(handle)  # closing the descriptor releases the lock
