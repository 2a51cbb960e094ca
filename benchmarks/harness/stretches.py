"""The thesis's test condition: σ over contiguous stretches of a walk's samples.

The thesis tested on "2000 samples" shown as one time series: one contiguous stretch of about 67 s,
where a suite's test σ is over 2,000 windows spread over every test walk. A stretch's σ varies with
the boundaries it happens to hold, so one stretch says little; the distribution over every stretch
says how likely a value is.

A paper test walk is 1,800 samples, shorter than a stretch: the test walks are joined in their order
and each selected model estimates at every sample whose window has filled (the exact online mode,
the model's own windows: the first ``window - 1`` samples of a walk have no estimate, so each join is
a reset and a boundary). σ (normalised by the training labels' σ) of every run of ``length``
consecutive estimates, starting every ``stride``; ``joins`` counts the walk starts inside each.

``[stretches]`` in a suite file (``length``, ``stride``) runs it on every finished cell, cached in the
cell's folder; the suite's ``stretches.parquet`` holds a row a cell, target and stretch.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from walkbench.simulation import jsonio, outputs
from walkbench.simulation.dataset import verify
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.replace import new_file

from .records import CellRecord

STRETCHES_TABLE = "stretches.parquet"
STRETCHES_DOC = "stretches.json"  # in a cell's folder
COLUMNS = ["cell", "cell_key", "target", "start", "length", "sigma", "joins"]
#: Predicted this many windows at a time: the paper test split's every window at once would be ~0.4 GB.
CHUNK = 8192
MAX_LENGTH = 1_000_000


@dataclass(frozen=True)
class StretchPlan:
    """``[stretches]``: stretches of ``length`` estimates, one starting every ``stride``."""

    length: int = 2000
    stride: int = 100


def parse_stretches(path: Path, table: Any) -> StretchPlan | None:
    """A suite file's ``[stretches]`` table, checked (None when the file has none)."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: stretches must be a table: [stretches]")
    unknown = sorted(set(table) - {"length", "stride"})
    if unknown:
        raise ConfigError(f"{path}: stretches: unknown key {unknown[0]!r}; expected length or stride")
    plan = StretchPlan(**table)
    for key, value in asdict(plan).items():
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_LENGTH:
            raise ConfigError(f"{path}: stretches.{key} = {value!r}: expected a whole number in [1, {MAX_LENGTH:,}]")
    return plan


def stretch_sigmas(error: np.ndarray, length: int, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """The starts and the σ (population standard deviation) of every run of ``length`` consecutive
    values of ``error`` ``(n,)`` starting every ``stride``; none when ``n < length``."""
    error = np.asarray(error, dtype=np.float64)
    starts = np.arange(0, len(error) - length + 1, stride, dtype=np.int64)
    if not len(starts):
        return starts, np.zeros(0)
    # Running sums give each stretch's mean and mean square in O(n).
    first = np.concatenate([[0.0], np.cumsum(error)])
    second = np.concatenate([[0.0], np.cumsum(error**2)])
    mean = (first[starts + length] - first[starts]) / length
    square = (second[starts + length] - second[starts]) / length
    return starts, np.sqrt(np.maximum(square - mean**2, 0.0))


def joins_in(walk: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """How many walk starts lie inside each stretch (a stretch within one walk has none)."""
    return walk[starts + length - 1] - walk[starts]


def summary(sigmas: np.ndarray, reference: float) -> dict[str, float]:
    """Median, 5th and 95th percentiles and minimum of ``sigmas``, and the share at or below ``reference``."""
    if not len(sigmas):
        return dict.fromkeys(("median", "p5", "p95", "min", "share_below"), float("nan"))
    return {
        "median": float(np.median(sigmas)),
        "p5": float(np.percentile(sigmas, 5)),
        "p95": float(np.percentile(sigmas, 95)),
        "min": float(np.min(sigmas)),
        "share_below": float(np.mean(sigmas <= reference)),
    }


def joined_errors(run_folder: Path, data: Path, manifest: dict) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """target -> the run's normalised errors at every test sample whose window filled, the test walks
    joined in order, and the walk (0-based) of each."""
    from walkbench.estimators.calling import predict_with_sigma

    from .runner import open_test

    opened = open_test(run_folder, data, manifest=manifest)  # the checks of bench eval, then its model
    test = opened.test.with_window(opened.test.window)  # every window, not the evenly spaced ones
    prediction = np.concatenate([predict_with_sigma(opened.estimator, chunk)[0] for chunk in test.X.batches(CHUNK)])
    error = prediction - test.y
    return {t: error[:, k] for k, t in enumerate(test.target_names)}, test.walk_of()


def _cell_stretches(record: CellRecord, folder: Path, plan: StretchPlan, manifests: dict) -> dict:
    """One cell's stretches document, reused from its folder when made for the same plan and data."""
    cell_folder = folder / "cells" / record.key
    doc_path = cell_folder / STRETCHES_DOC
    data = Path(str(record.spec["data"]))
    if str(data) not in manifests:
        manifests[str(data)] = verify(data)
    data_hash = str(manifests[str(data)]["hash"])
    if doc_path.is_file():
        try:
            kept = json.loads(doc_path.read_text())
        except (OSError, ValueError):
            kept = None
        if _intact(kept, plan, data_hash):
            return kept
    errors, walk = joined_errors(cell_folder / "run", data, manifests[str(data)])
    targets = {}
    for target, error in errors.items():
        starts, sigmas = stretch_sigmas(error, plan.length, plan.stride)
        targets[target] = {
            "start": starts.tolist(),
            "sigma": sigmas.tolist(),
            "joins": joins_in(walk, starts, plan.length).tolist(),
        }
    document = {"plan": asdict(plan), "data_hash": data_hash, "n_estimates": len(walk), "targets": targets}
    jsonio.write(doc_path, document)
    outputs.record(cell_folder, outputs.CELL, doc_path)
    return document


def _intact(kept: Any, plan: StretchPlan, data_hash: str) -> bool:
    """Whether a kept document is one this plan and data made, whole (every list as long as its starts)."""
    if not isinstance(kept, dict) or kept.get("plan") != asdict(plan) or kept.get("data_hash") != data_hash:
        return False
    targets = kept.get("targets")
    return isinstance(targets, dict) and all(
        isinstance(v, dict)
        and all(isinstance(v.get(k), list) for k in ("start", "sigma", "joins"))
        and len(v["start"]) == len(v["sigma"]) == len(v["joins"])
        for v in targets.values()
    )


def run_stretches(folder: Path, plan: StretchPlan, records: list[CellRecord], log=print) -> Path:
    """The stretches of every finished cell of ``records``; write and return ``stretches.parquet``."""
    rows = []
    manifests: dict[str, dict] = {}
    for record in (r for r in records if r.status == "ok"):
        document = _cell_stretches(record, folder, plan, manifests)
        for target, values in document["targets"].items():
            for start, sigma, joins in zip(values["start"], values["sigma"], values["joins"]):
                rows.append(
                    {"cell": record.name, "cell_key": record.key, "target": target, "start": start}
                    | {"length": plan.length, "sigma": sigma, "joins": joins}
                )
    path = folder / STRETCHES_TABLE
    with new_file(path) as temporary:
        pd.DataFrame(rows, columns=COLUMNS).to_parquet(temporary, index=False)
    outputs.record(folder, outputs.SUITE, path)
    log(f"stretches: {len(rows)} of {plan.length} estimates every {plan.stride} over the joined test walks")
    return path
