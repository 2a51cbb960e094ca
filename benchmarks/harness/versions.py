"""Which code made a result: the code version a run or suite cell is cached and labelled under, and
the git commit of the checkout a suite ran from.

The code version covers what shapes the numbers: the package version, the simulation, the
estimators, the harness files named in ``RESULT_CODE`` and, for a plugin estimator, its whole
distribution (``plugin_source``). Reports and the CLI are left out: changing how a result is shown
does not make it stale.
"""

from __future__ import annotations

import hashlib
import inspect
import subprocess
from pathlib import Path

from .plugin_source import plugin_digest

#: The harness files whose code shapes a run's numbers or its ``metrics.json`` (reports and the CLI do not).
RESULT_CODE = (
    "runner.py",
    "data.py",
    "dataset_info.py",
    "estimator_params.py",
    "metrics.py",
    "online.py",
    "online_measure.py",
    "spec.py",
    "records.py",
)
_HARNESS = Path(__file__).resolve().parent
#: The installed walkbench package: simulation/ and estimators/ are its subpackages (in a checkout,
#: links to the repository's folders).
_PACKAGE = Path(__file__).parent.parent
_ESTIMATORS = (_PACKAGE / "estimators").resolve()


def code_version(cls: type | None = None) -> str:
    """Version of the code behind a run: package version, the simulation, the estimators, the
    harness files that compute results, and, for a plugin ``cls``, its whole distribution."""
    from walkbench.simulation.version import package_version, source_digest

    digest = hashlib.sha256(source_digest(str(_ESTIMATORS)).encode())
    for name in RESULT_CODE:
        digest.update((_HARNESS / name).read_bytes())
    if cls is not None:
        source = inspect.getsourcefile(cls)
        if source and not Path(source).resolve().is_relative_to(_ESTIMATORS):
            digest.update(plugin_digest(cls).encode())
    simulation = source_digest(str((_PACKAGE / "simulation").resolve()))
    return f"{package_version()}+sim.{simulation}+est.{digest.hexdigest()[:12]}"


def git_commit() -> str | None:
    """The commit of the checkout this code runs from (``+dirty`` with uncommitted changes), if any."""
    try:
        head = subprocess.run(
            ["git", "-C", str(_HARNESS), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(_HARNESS), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{head}+dirty" if dirty else head
