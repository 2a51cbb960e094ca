"""Reading a suite folder back for a report: ``suite.json``, ``results.parquet`` and the cells' runs,
checked so that a damaged or edited file is one line (``ConfigError``), never a traceback."""

from __future__ import annotations

import json
import re
from numbers import Number
from pathlib import Path

from walkbench.simulation.errors import ConfigError

#: ``suite.json`` entries a report reads, and the types it reads them as.
SUITE_KEYS = {
    "suite": str,
    "profile": str,
    "dataset_hash": str,
    "code_version": str,
    "cells": list,
    "jobs": Number,
    "wall_seconds": Number,
    "cells_run": Number,
    "cell_seconds": Number,
}
CELL_KEYS = {"name": str, "key": str, "status": str}
#: The suite folder's long-form results table.
RESULTS = "results.parquet"
#: A predictions column of the predictive σ as runs before walkbench 0.2 named it.
_OLD_SIGMA = re.compile(r"^(slope|compliance)_std(_phys)?$")
RESULT_COLUMNS = ("cell", "status", "trial", "target", "metric", "value")


def _damaged(path: Path, what: str) -> ConfigError:
    return ConfigError(f"{path} {what}; rerun `bench suite` to rewrite it")


def read_suite_doc(folder: Path) -> dict:
    path = folder / "suite.json"
    try:
        document = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise _damaged(path, f"is corrupt ({type(exc).__name__})") from None
    if not isinstance(document, dict):
        raise _damaged(path, "is not a suite document")
    for key, kind in SUITE_KEYS.items():
        if not isinstance(document.get(key), kind) or isinstance(document.get(key), bool):
            raise _damaged(path, f"is malformed: {key} must be a {kind.__name__.lower()}")
    for cell in document["cells"]:
        if not isinstance(cell, dict) or not all(isinstance(cell.get(k), t) for k, t in CELL_KEYS.items()):
            raise _damaged(path, "is malformed: every cell needs a name, key and status")
        seconds = cell.get("seconds")
        if seconds is not None and (not isinstance(seconds, Number) or isinstance(seconds, bool)):
            raise _damaged(path, f"is malformed: cell {cell['name']!r} seconds must be a number")
        if "/" in cell["key"] or cell["key"] in ("", ".", ".."):
            raise _damaged(path, f"is malformed: cell key {cell['key']!r}")
    if not isinstance(document.get("stale_cells", []), list):
        raise _damaged(path, "is malformed: stale_cells must be a list")
    return document


def read_results(folder: Path, name: str):
    import pandas as pd

    path = folder / name
    try:
        frame = pd.read_parquet(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for damaged files
        raise _damaged(path, f"cannot be read ({type(exc).__name__})") from None
    missing = [c for c in RESULT_COLUMNS if c not in frame.columns]
    if missing:
        raise _damaged(path, f"is malformed: no column {', '.join(missing)}")
    if not pd.api.types.is_numeric_dtype(frame["value"]):
        raise _damaged(path, "is malformed: value must be numbers")
    return frame


def read_cell_run(folder: Path, cell: dict) -> dict:
    """A finished cell's metrics and predictions (the predictive σ as ``<target>_sigma`` whatever
    version wrote the run)."""
    import pandas as pd

    if not (folder / "cells").is_dir():
        raise ConfigError(
            f"{folder} holds no cells/: its report can only be made where the suite ran (a "
            f"results folder keeps the report, the table and suite.json, not the runs)"
        )
    run = folder / "cells" / cell["key"] / "run"
    try:
        metrics = json.loads((run / "metrics.json").read_text())
        predictions = pd.read_parquet(run / "predictions.parquet")
        # Runs made before walkbench 0.2 called the predictive σ "<target>_std": the same column.
        predictions = predictions.rename(columns=lambda c: _OLD_SIGMA.sub(r"\1_sigma\2", c))
    except Exception as exc:  # noqa: BLE001 - json, OS and pyarrow errors alike
        raise ConfigError(
            f"cell {cell['name']!r} of {folder} is damaged ({type(exc).__name__} reading {run}); "
            f"rerun `bench suite`, which reruns broken cells"
        ) from None
    if not isinstance(metrics, dict) or not isinstance(metrics.get("n_test"), int):
        raise ConfigError(
            f"cell {cell['name']!r} of {folder}: {run / 'metrics.json'} is malformed; rerun `bench suite`"
        )
    return {"metrics": metrics, "predictions": predictions}
