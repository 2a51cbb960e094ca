"""Strict JSON for every file walkbench writes: no ``NaN`` or ``Infinity``, which JSON does not have.

A non-finite float becomes ``null`` (the writer may add a reason beside it); numpy scalars and
arrays become plain numbers and lists; tuples become lists. ``allow_nan=False`` then guarantees
that nothing non-standard slips through.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import DatasetError


def finite(value):
    """``value`` with every non-finite float replaced by ``None`` and numpy types made plain."""
    if isinstance(value, dict):
        return {str(k): finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return finite(value.tolist())
    if isinstance(value, np.generic):
        return finite(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def read(path: str | os.PathLike, *, missing: str, hint: str, error: type[Exception] = DatasetError):
    """The JSON document at ``path``; ``error`` in one line when there is no such file (``missing``)
    or it is not JSON (with ``hint``: what the user can do)."""
    path = Path(path)
    if not path.is_file():
        raise error(missing)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{path} is corrupt ({type(exc).__name__}); {hint}") from None


def dumps(value, **kwargs) -> str:
    """Strict JSON text of ``value`` (see ``finite``)."""
    return json.dumps(finite(value), allow_nan=False, **kwargs)


#: Names of the moment's files ``write`` writes before renaming them into place.
TEMP_PREFIX = ".walkbench-tmp-"


def write(path: str | os.PathLike, value, *, indent: int | None = 1, **kwargs) -> Path:
    """Write ``value`` to ``path`` as strict JSON, atomically: into a file of its own beside it, then
    renamed over it, so that an interrupted write never leaves half a file; returns the path."""
    path = Path(path)
    handle, temporary = tempfile.mkstemp(prefix=TEMP_PREFIX, suffix=".json", dir=path.parent)
    try:
        with os.fdopen(handle, "w") as stream:
            stream.write(dumps(value, indent=indent, **kwargs) + "\n")
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
    return path
