"""Write one file whole or not at all, and never through a link.

The content goes into a new file beside the target, which is then renamed over it: an interrupted
write never leaves half a file, and a link at the target's name is replaced by the new file rather
than written through (the file it pointed at is untouched). The new file gets the permissions an
ordinary ``open`` would give it under the process's umask, so that colleagues can read results on a
shared machine.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

#: Names of the moment's files written before they are renamed into place.
TEMP_PREFIX = ".walkbench-tmp-"


def umask() -> int:
    """The process's umask: read from ``/proc/self/status`` where Linux shows it (nothing changes),
    else set and put back at once."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def new_file(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so that writers that read the format
    from the name still do); on a clean exit, rename it over ``path``. On an error it is removed."""
    path = Path(path)
    handle, name = tempfile.mkstemp(prefix=TEMP_PREFIX, suffix=path.suffix, dir=path.parent)
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        os.chmod(temporary, 0o666 & ~umask())
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
