"""Strict JSON for every file walkbench writes: no ``NaN`` or ``Infinity``, which JSON does not have.

A non-finite float becomes ``null`` (the writer may add a reason beside it); numpy scalars and
arrays become plain numbers and lists; tuples become lists. ``allow_nan=False`` then guarantees
that nothing non-standard slips through.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from .errors import DatasetError
from .replace import new_file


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
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise error(f"{path} is corrupt ({type(exc).__name__}); {hint}") from None


def dumps(value, **kwargs) -> str:
    """Strict JSON text of ``value`` (see ``finite``)."""
    return json.dumps(finite(value), allow_nan=False, **kwargs)


def write(path: str | os.PathLike, value, *, indent: int | None = 1, **kwargs) -> Path:
    """Write ``value`` to ``path`` as strict JSON, whole or not at all and never through a link
    (``replace.new_file``); returns the path."""
    path = Path(path)
    text = dumps(value, indent=indent, **kwargs) + "\n"
    with new_file(path) as temporary:
        temporary.write_text(text)
    return path
