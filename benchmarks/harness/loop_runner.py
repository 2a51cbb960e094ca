"""A suite's closed loop: every ground walked blind, by the oracle and by every finished cell's
model, cached, into ``closed_loop.parquet`` (one row a walk: ``closed_loop.COLUMNS``).

The walks of one walker on one ground are one unit of work, kept as it finishes: the blind and
oracle walks in the suite folder's ``loops/``, a cell's estimated walks in its own folder's
``loops/``, each as ``<key>.parquet`` beside ``<key>.json`` (what was walked and the parquet's
sha256), under a key of the ground, the walker, the plan and the code that walks; a rerun
reuses a unit whose files check out and walks it again otherwise, so an interrupted suite loses
only the unit in progress. A cell's model streams in its estimator's ``stateful`` mode where it
has one (one step a sample), in ``exact`` otherwise.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from walkbench.simulation import jsonio, outputs
from walkbench.simulation.integrity import file_sha256
from walkbench.simulation.replace import new_file
from walkbench.simulation.version import code_version as simulation_version

from .cell_check import kept_document
from .closed_loop import COLUMNS, Ground, LoopPlan, Walker, walk_ground
from .estimator_params import resolve_estimator
from .loop_spec import BLIND_GAIT, plan_for
from .online_model import stream_modes
from .records import CellRecord

#: The suite folder's table of every walk in the loop.
LOOP_TABLE = "closed_loop.parquet"
#: Where a suite's (and a cell's) walks in the loop are kept.
LOOPS_DIR = "loops"
#: The harness files whose code walks the loop (their digest is part of each unit's key).
LOOP_CODE = ("closed_loop.py", "beliefs.py", "walk.py", "loop_metrics.py", "online_model.py", "model_gait.py")


def loop_code() -> str:
    """The version of the code that walks the loop: the simulation's and these harness files'."""
    digest = hashlib.sha256(simulation_version().encode())
    for name in LOOP_CODE:
        digest.update((Path(__file__).parent / name).read_bytes())
    return digest.hexdigest()[:16]


def run_loops(
    folder: Path,
    grounds: tuple[Ground, ...],
    plan: LoopPlan,
    records: list[CellRecord],
    *,
    profile: str,
    trainings: dict[str, str],
    jobs: int = 1,
    log: Callable[..., object] = print,
) -> Path:
    """Walk every ground by every walker (``trainings``: cell name -> its training data's name);
    write and return ``closed_loop.parquet``. A unit that cannot be walked (a model that does not
    stream) is logged and left out; the others go on."""
    plan = plan_for(plan, profile)
    version = loop_code()
    # (the folder whose marker records the unit's files, its kind, the walker)
    units: list[tuple[Path, outputs.FolderKind, Walker]] = []
    for controller in ("blind", "oracle"):
        units.append((folder, outputs.SUITE, Walker(controller)))
    for record in (r for r in records if r.status == "ok"):
        cell_folder = folder / "cells" / record.key
        units.append((cell_folder, outputs.CELL, _walker(record, cell_folder, trainings)))
    frames, walked, reused = [], 0, 0
    for ground in grounds:
        for owner, kind, walker in units:
            try:
                frame, was_cached = _unit(owner, kind, ground, walker, plan, version, jobs)
            except Exception as exc:  # noqa: BLE001 - one walker that fails is logged, the others go on
                who = walker.estimator or walker.controller
                log(f"  closed loop: {who} on {ground.name}: {type(exc).__name__}: {exc}")
                continue
            frames.append(frame)
            walked += not was_cached
            reused += was_cached
    log(f"closed loop: {len(grounds)} ground(s) x {len(units)} walker(s): {walked} walked, {reused} reused")
    table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=COLUMNS)
    path = folder / LOOP_TABLE
    with new_file(path) as temporary:
        table[COLUMNS].to_parquet(temporary, index=False)
    outputs.record(folder, outputs.SUITE, path)
    return path


def _walker(record: CellRecord, cell_folder: Path, trainings: dict[str, str]) -> Walker:
    """A finished cell as a walker: its model in its best streaming mode, named by its estimator,
    or where the cell sets hyperparameters of its own by the cell's name less a ``_<training>``
    suffix (``lstm_tuned``, and ``lstm_tuned_adapted_gait`` trained on ``adapted_gait``)."""
    spec = record.spec
    cls = resolve_estimator(str(spec["estimator"]))
    mode = "stateful" if "stateful" in stream_modes(cls) else "exact"
    training = trainings.get(record.name, BLIND_GAIT)
    name = str(spec["estimator"])
    if spec.get("params"):
        name = record.name.split("[")[0].removesuffix(f"_{training}")
    return Walker("estimated", str(cell_folder / "run"), mode, estimator=name, training=training, cell=record.name)


def _unit(
    owner: Path, kind: outputs.FolderKind, ground: Ground, walker: Walker, plan: LoopPlan, version: str, jobs: int
) -> tuple[pd.DataFrame, bool]:
    """The walks of ``walker`` on ``ground``: reused from ``owner``'s ``loops/`` when its files
    check out, else walked and kept there (recorded in ``owner``'s marker, of ``kind``)."""
    place = owner / LOOPS_DIR
    described = {
        "ground": dataclasses.asdict(ground),
        "walker": {**dataclasses.asdict(walker), "run_folder": None},  # the run is the cell's: its key says which
        "plan": dataclasses.asdict(plan),
        "code": version,
    }
    key = hashlib.sha256(json.dumps(described, sort_keys=True, default=str).encode()).hexdigest()[:16]
    doc_path, table_path = place / f"{key}.json", place / f"{key}.parquet"
    cached = _cached(doc_path, table_path)
    if cached is not None:
        return cached, True
    rows = walk_ground(ground, walker, plan, jobs=jobs)
    place.mkdir(parents=True, exist_ok=True)
    with new_file(table_path) as temporary:
        pd.DataFrame(rows, columns=COLUMNS).to_parquet(temporary, index=False)
    jsonio.write(doc_path, {**described, "walks": len(rows), "table_sha256": file_sha256(table_path)})
    outputs.record(owner, kind, table_path, doc_path)
    return pd.read_parquet(table_path), False


def _cached(doc_path: Path, table_path: Path) -> pd.DataFrame | None:
    """A unit walked before, if its JSON reads and its parquet has the checksum it records."""
    document = kept_document(doc_path, table_path, "table_sha256")
    if document is None:
        return None
    frame = pd.read_parquet(table_path)
    return frame if list(frame.columns) == COLUMNS and len(frame) == document.get("walks") else None
