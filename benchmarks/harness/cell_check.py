"""Whether a cached suite cell can be reused: its files are read back and checked, not assumed.

A cell counts as done only when its record parses, and for an ``ok`` cell, when the run's
``metrics.json`` parses with the keys the results table reads (``RunResult.from_document``),
``predictions.parquet`` reads with ``n_test`` rows, the model's ``estimator.json`` exists, and every
file still has the sha256 recorded in ``cell.json`` when the cell finished. Anything else is a
broken cell: it is run again.
"""

from __future__ import annotations

import json
from pathlib import Path

from walkbench.simulation import outputs
from walkbench.simulation.integrity import file_sha256

from .records import CellRecord, RunResult

CELL_DOC = "cell.json"
METRICS_KEYS = ("trials", "selected_trial", "test", "n_test", "n_params")


def run_checksums(run: Path) -> dict[str, str]:
    """sha256 of every file of a finished run folder, by its path inside the folder: the record its
    marker took when it was published (``walkbench.simulation.outputs``), not a second hashing of the files."""
    record = outputs.read_record(run)
    return dict(record["files"]) if record is not None else {}


def run_is_intact(run: Path, recorded: dict | None) -> bool:
    try:
        document = json.loads((run / "metrics.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return False
    if (
        not isinstance(document, dict)
        or not all(k in document for k in METRICS_KEYS)
        or not isinstance(document["trials"], list)
        or not isinstance(document["n_test"], int)
    ):
        return False
    try:
        RunResult.from_document(document)  # what the results table reads it as
    except (KeyError, TypeError, AttributeError, ValueError):
        return False
    if not (run / "model" / "estimator.json").is_file():
        return False
    try:
        import pyarrow.parquet as pq

        rows = pq.ParquetFile(run / "predictions.parquet").metadata.num_rows
    except Exception:  # noqa: BLE001 - missing, truncated or foreign: not a finished cell
        return False
    if rows != document["n_test"]:
        return False
    if recorded is not None:
        if not isinstance(recorded, dict):
            return False  # a damaged record: run the cell again
        for name, digest in recorded.items():
            path = run / str(name)
            if not isinstance(digest, str) or not path.is_file() or file_sha256(path) != digest:
                return False
    return True


def finished(folder: Path) -> CellRecord | None:
    """The record of a cell that is done and intact (``ok`` or ``skipped``), else None (run it again)."""
    path = folder / CELL_DOC
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None
    if (
        not isinstance(record, dict)
        or record.get("status") not in ("ok", "skipped")
        or not isinstance(record.get("spec"), dict)
        or not isinstance(record.get("name"), str)
    ):
        return None
    if record["status"] == "ok" and not run_is_intact(folder / "run", record.get("files")):
        return None
    return CellRecord.from_document(record)


def kept_document(doc_path: Path, table_path: Path, checksum_key: str) -> dict | None:
    """The JSON document kept beside a table (a shifted test's, a closed-loop unit's), if it reads
    as a JSON object and the table still has the sha256 it records under ``checksum_key``; else None."""
    if not (doc_path.is_file() and table_path.is_file()):
        return None
    try:
        document = json.loads(doc_path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not isinstance(document, dict) or document.get(checksum_key) != file_sha256(table_path):
        return None
    return document
