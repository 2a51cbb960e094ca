"""Arguments of the public Python functions, checked where they come in: one ``ConfigError`` line
naming the argument and what it takes, instead of a ``TypeError`` from deep inside a library."""

from __future__ import annotations

import os
from pathlib import Path

from .errors import ConfigError


def as_path(value: object, name: str) -> Path:
    """``value`` as a ``Path`` where it is a ``str`` or ``os.PathLike`` (not empty), else ``ConfigError``."""
    if isinstance(value, bool) or not isinstance(value, (str, os.PathLike)) or str(value) == "":
        raise ConfigError(f"{name} must be a path (str or os.PathLike), got {type(value).__name__} {value!r:.60}")
    return Path(value)
