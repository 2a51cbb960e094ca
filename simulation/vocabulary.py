"""The words the three packages share, each defined here once.

- ``TARGETS``: the labels an estimator predicts, with their units. ``slope`` is the ground's slope
  under the walker in degrees. ``compliance`` is the thesis's word for the second label, kept as the
  column name; it holds the ground **stiffness kp in N/m** (larger is harder ground), the kp of the
  contact springs (section 3.2). Axes and tables say so: ``physical_axis`` and ``physical_unit``
  ("stiffness kp (N/m)", "compliance σ (stiffness kp, N/m)").
- ``TARGET_SETS``: what a run's ``targets`` flag may name (``both`` trains one shared model).
- ``FEATURE_GROUPS``: what a run's ``features`` flag may name (groups of the feature schema).
- ``LABEL_SOURCES``: which segment a sample is labelled with (a run's ``label`` flag): ``hip``, the
  segment under the hip (the thesis's label, columns ``slope`` and ``compliance``), or ``stance``,
  the segment under the current stance foot's centre of mass (columns ``slope_stance`` and
  ``compliance_stance``; the right foot in FSM states 1-2, the left in 3-4). ``label_columns(source)``
  maps each target to its column. A format-1 dataset has only the ``hip`` columns.
- ``META_COLUMNS``: the columns of a split that are neither features nor labels. ``label_seen`` says
  whether a sole vertex of either foot touches, or has touched since the hip entered it, the
  segment under the hip: whether the ``hip`` label could be sensed at all (format 2; a format-1
  dataset lacks the column).
- ``std`` and ``sigma``: ``std`` is always the spread of an error (``metrics.json``'s
  ``test.<target>.std``, "slope σ" in the reports); ``sigma`` is always an estimator's own
  predictive uncertainty (``<target>_sigma`` in ``predictions.parquet`` and walk tables,
  ``Estimate.sigma``; ``predict(X, return_std=True)`` keeps scikit-learn's keyword).
- A walk and an episode are one thing, and the code says ``walk`` (a walk's number is its
  ``index``); only the files keep ``episode``: the dataset's ``episode`` column, the manifest's
  ``episodes`` keys and the ``--episodes`` flag (dataset hashes must not move).
- ``label`` names the truth; which segment it is taken from is the ``label_source`` (``hip`` or
  ``stance``), spelled ``label`` only where files and flags have it: ``--label``, the suite key,
  ``metrics.json``'s ``spec.label`` and the tables' column.
- ``PROFILES``: the named dataset sizes (their values live with the dataset config).
- ``CONTROLLERS``: what drives the walker's terrain belief. ``blind`` (no belief: the thesis's
  walker), ``oracle`` (the simulator's truth) or ``estimated`` (a run's streamer); a dataset is
  walked by one of ``DATASET_CONTROLLERS``, ``estimated`` only with the run whose model walks it.
- ``BACKENDS``: the ways walks and suite cells are fanned out over processes.
- ``cpu_count()``: the cores this process may use (its affinity where the platform has one).
"""

from __future__ import annotations

import os
from pathlib import Path

from .config import PROFILES as _PROFILE_SIZES

TARGETS: dict[str, str] = {"slope": "deg", "compliance": "N/m"}
TARGET_SETS: dict[str, tuple[str, ...]] = {"both": tuple(TARGETS), "slope": ("slope",), "compliance": ("compliance",)}
FEATURE_GROUPS: tuple[str, ...] = ("all", "state", "forces")
LABEL_SOURCES: tuple[str, ...] = ("hip", "stance")
CONTROLLERS: tuple[str, ...] = ("blind", "oracle", "estimated")
DATASET_CONTROLLERS: tuple[str, ...] = CONTROLLERS
META_COLUMNS: tuple[str, ...] = ("episode", "t", "hip_x", "segment", "boundary_dist", "fsm_state", "label_seen")


#: What each target measures, as axes and tables name it (the target names stay the thesis's).
QUANTITIES: dict[str, str] = {"slope": "slope", "compliance": "stiffness kp"}


def physical_unit(target: str) -> str:
    """A target's unit as a table's column says it: ``deg``; ``stiffness kp, N/m`` for ``compliance``."""
    unit = TARGETS.get(target, "")
    quantity = QUANTITIES.get(target, target)
    return unit if quantity == target else f"{quantity}, {unit}"


def physical_axis(target: str) -> str:
    """A target's physical axis label: ``slope (deg)``, ``stiffness kp (N/m)``."""
    return f"{QUANTITIES.get(target, target)} ({TARGETS.get(target, '')})"


def label_columns(source: str = "hip") -> dict[str, str]:
    """Target name -> the split column holding its label from ``source`` (``hip`` or ``stance``)."""
    if source not in LABEL_SOURCES:
        raise ValueError(f"unknown label source {source!r}; known: {', '.join(LABEL_SOURCES)}")
    suffix = "" if source == "hip" else f"_{source}"
    return {name: f"{name}{suffix}" for name in TARGETS}


PROFILES: tuple[str, ...] = tuple(_PROFILE_SIZES)
BACKENDS: tuple[str, ...] = ("loky", "dask")


def label_schema() -> list[dict]:
    """The manifest's ``labels`` entries: each target's name and unit."""
    return [{"name": name, "unit": unit} for name, unit in TARGETS.items()]


def cpu_count() -> int:
    """The cores this process may run on (at least 1): its CPU affinity, capped by a cgroup CPU quota."""
    cores = max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    quota = _cgroup_quota()
    return max(1, min(cores, int(quota))) if quota is not None else cores


def _cgroup_quota() -> float | None:
    """The cgroup's CPU quota in cores (``cpu.max``, cgroup v2; ``cfs_quota_us``, v1), or None for none."""
    try:
        text = Path("/sys/fs/cgroup/cpu.max").read_text().split()  # "max 100000" or "200000 100000"
        if text and text[0] != "max":
            return float(text[0]) / float(text[1])
        return None
    except (OSError, ValueError, IndexError):
        pass
    try:
        quota = float(Path("/sys/fs/cgroup/cpu/cpu.cfs_quota_us").read_text())
        period = float(Path("/sys/fs/cgroup/cpu/cpu.cfs_period_us").read_text())
    except (OSError, ValueError):
        return None
    return quota / period if quota > 0 and period > 0 else None


def free_cores() -> int:
    """How many of ``cpu_count``'s cores are idle now, by the last minute's load (at least 1): the
    torch threads a run takes by default, so that a busy machine is not oversubscribed (two threads
    on a 2-core machine already running two other jobs made training many times slower)."""
    cores = cpu_count()
    try:
        load = os.getloadavg()[0]
    except OSError:
        return cores
    return max(1, min(cores, int(cores - load + 0.5)))
