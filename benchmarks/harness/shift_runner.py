"""A suite's shifts: every finished cell's saved model tested on every shift, cached, into ``shifts.parquet``.

For each shift (``walkbench.harness.shift``) and each finished cell, the model the cell selected is
tested on the shift's test windows, 2,000 evenly spaced as in a run: a terrain shift's own walks
(made or reused once per shift), or the suite's test walks with the sensors changed. Each test is
written into the cell's folder, ``shifts/<key>.json`` (metrics, null notes, what it tested on) and
``shifts/<key>.parquet`` (one row a window, as a run's ``predictions.parquet``: truth, prediction
and sigma per target), under a key of the shift's spec and the tested data's hash; a rerun reuses
a test whose parquet still matches the checksum its JSON records, and tests again otherwise. The
suite's ``shifts.parquet`` is the long-form table of them all: one row per cell x shift x target x
metric.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from walkbench.simulation import jsonio, outputs
from walkbench.simulation.dataset import verify
from walkbench.simulation.integrity import file_sha256
from walkbench.simulation.replace import new_file

from .cell_check import kept_document
from .records import CellRecord
from .runner import open_test, predictions_frame, test_model
from .shift import Shift, apply_sensors, terrain_dataset

#: The suite folder's table of every shifted test.
SHIFTS_TABLE = "shifts.parquet"
#: A cell folder's subfolder of its shifted tests.
SHIFTS_DIR = "shifts"


def run_shifts(
    folder: Path,
    shifts: tuple[Shift, ...],
    records: list[CellRecord],
    *,
    profile: str,
    dataset: Path,
    jobs: int = 1,
    progress: bool = False,
    log: Callable[..., object] = print,
) -> Path:
    """Test every finished cell of ``records`` on every shift; write and return ``shifts.parquet``.

    A test that cannot be made (a shift of features the cell's model does not read, an estimator that
    fails on the shifted windows) is recorded with its reason in the table's ``note`` and the others
    go on."""
    data_for = {  # a terrain shift's walks made (or reused) once, before any test
        s.name: terrain_dataset(s, profile, jobs=jobs, progress=progress) if s.terrain else dataset for s in shifts
    }
    manifests = {str(d): verify(d) for d in set(data_for.values())}  # each dataset checked once
    rows = []
    finished = [r for r in records if r.status == "ok"]
    tested = reused = failed = 0
    for record in finished:
        run_folder = folder / "cells" / record.key / "run"
        for shift in shifts:
            data = data_for[shift.name]
            try:
                key, document, was_cached = _shifted_test(run_folder, shift, data, manifests[str(data)])
            except Exception as exc:  # noqa: BLE001 - one test that fails is recorded, the others go on
                failed += 1
                note = f"{type(exc).__name__}: {exc}".splitlines()[0]
                log(f"  shift {shift.name} of cell {record.name}: {note}")
                rows += _rows(record, shift, "", {"test": {}}, note)
                continue
            tested += not was_cached
            reused += was_cached
            rows += _rows(record, shift, key, document)
    log(
        f"shifts: {len(shifts)} shift(s) x {len(finished)} cell(s): {tested} tested, {reused} reused"
        + (f", {failed} failed" if failed else "")
    )
    path = folder / SHIFTS_TABLE
    with new_file(path) as temporary:
        pd.DataFrame(rows, columns=COLUMNS).to_parquet(temporary, index=False)
    outputs.record(folder, outputs.SUITE, path)
    return path


#: ``shifts.parquet``'s columns; ``cell_key`` and ``key`` name the test's files,
#: ``cells/<cell_key>/shifts/<key>.parquet``.
COLUMNS = [
    "cell", "cell_key", "key", "estimator", "window", "shift", "description", "terrain", "target", "metric", "value",
    "note",
]  # fmt: skip


def _rows(record: CellRecord, shift: Shift, key: str, document: dict, note: str = "") -> list[dict]:
    """The table's rows of one test: a row per target and metric (one row with the note, and no
    value, for a test that could not be made)."""
    spec = record.spec
    base = {
        "cell": record.name,
        "cell_key": record.key,
        "key": key,
        "estimator": spec.get("estimator"),
        "window": spec.get("window"),
        "shift": shift.name,
        "description": shift.describe(),
        "terrain": shift.terrain,
    }
    out = []
    for target, values in document["test"].items():
        for metric, value in values.items():
            value = np.nan if value is None else value
            out.append({**base, "target": target, "metric": metric, "value": value, "note": ""})
    return out or [{**base, "target": "", "metric": "", "value": np.nan, "note": note}]


def _shifted_test(run_folder: Path, shift: Shift, data: Path, manifest: dict) -> tuple[str, dict, bool]:
    """The shifted test's key and document, and whether it was reused from the cell folder (when
    its files check out); ``manifest`` is ``verify(data)``'s."""
    data_hash = str(manifest["hash"])
    place = run_folder.parent / SHIFTS_DIR
    key = shift.key(data_hash)
    doc_path, table_path = place / f"{key}.json", place / f"{key}.parquet"
    cached = _cached(doc_path, table_path)
    if cached is not None:
        return key, cached, True
    opened = open_test(run_folder, data, manifest=manifest)
    test = apply_sensors(opened.test, shift)
    result = test_model(opened, test)
    frame = predictions_frame(result.prediction, test, result.sigma)
    place.mkdir(parents=True, exist_ok=True)
    with new_file(table_path) as temporary:
        frame.to_parquet(temporary, index=False)
    document = {
        "shift": shift.to_dict(),
        "data": str(data),
        "data_hash": data_hash,
        "n_test": len(test),
        "test": result.metrics,
        "notes": result.notes,
        "predictions_sha256": file_sha256(table_path),
    }
    jsonio.write(doc_path, document)
    outputs.record(run_folder.parent, outputs.CELL, table_path, doc_path)
    return key, json.loads(doc_path.read_text()), False


def _cached(doc_path: Path, table_path: Path) -> dict | None:
    """A shifted test written before, if its JSON reads and its parquet has the checksum it records."""
    document = kept_document(doc_path, table_path, "predictions_sha256")
    return document if document is not None and isinstance(document.get("test"), dict) else None


def shifted_predictions(folder: Path, cell_key: str, key: str) -> pd.DataFrame | None:
    """A cell's test predictions under a shift (the keys of its ``shifts.parquet`` rows), for the
    report's intervals; None when the files are missing or do not match their checksum."""
    place = Path(folder) / "cells" / cell_key / SHIFTS_DIR
    doc_path, table_path = place / f"{key}.json", place / f"{key}.parquet"
    return pd.read_parquet(table_path) if _cached(doc_path, table_path) is not None else None
