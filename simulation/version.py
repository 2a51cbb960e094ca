"""The code version stamped on everything generated: package version plus a hash of the sources."""

from __future__ import annotations

import functools
import hashlib
from importlib import metadata
from pathlib import Path


@functools.cache
def source_digest(package_dir: str) -> str:
    """Hash of every ``.py`` file of a package folder, so that a code change changes the version."""
    digest = hashlib.sha256()
    for path in sorted(Path(package_dir).rglob("*.py")):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def package_version() -> str:
    try:
        return metadata.version("walkbench")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def code_version() -> str:
    """``<version>+sim.<digest of simulation/>``: changes whenever the simulation code does."""
    return f"{package_version()}+sim.{source_digest(str(Path(__file__).parent))}"
