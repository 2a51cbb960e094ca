"""From a finished suite folder's results to one typed row per cell, and the cells' own documents.

``cell_rows`` condenses the long-form ``results.parquet`` (one value a row) into a ``CellRow`` per
cell: the validation losses of its trials and, per target, the selected trial's test errors with the
trials' spread. Ranking, tables, the thesis comparison and the figures all read these rows, so the
shape of a row is declared here once. ``cell_documents`` reads what the rows do not hold (each
finished cell's ``metrics.json`` and test predictions), through ``walkbench.harness.suite_files``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from walkbench.harness import metrics, suite_files
from walkbench.harness.spec import RunSpec
from walkbench.simulation.vocabulary import TARGETS

NAN = float("nan")


@dataclass(frozen=True)
class TargetErrors:
    """One target's test errors in a cell. ``mean``, ``std`` (normalised by the training labels' σ),
    ``std_phys`` (in the target's unit) and ``std_far``/``std_near`` (away from / near a segment
    boundary) are the selected trial's; ``std_trials`` is every trial's σ and ``std_ci`` a bootstrap
    interval of their mean; ``std_seen``/``std_unseen`` (windows whose label could / could not be
    sensed) and ``share_unseen`` the selected trial's. A metric the results do not hold reads as nan
    (printed as "–")."""

    mean: float
    std: float
    std_phys: float = NAN
    std_far: float = NAN
    std_near: float = NAN
    std_trials: tuple[float, ...] = ()
    std_ci: tuple[float, float] = (NAN, NAN)
    std_seen: float = NAN
    std_unseen: float = NAN
    share_unseen: float = NAN
    #: The selected trial's predictive-sigma metrics (``nll``, ``z_std``, ``coverage_<p>``), the
    #: finite ones; empty for an estimator without a sigma or a run made before runs measured it.
    sigma: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class CellRow:
    """One cell of a suite, summarised. ``note`` says why a cell did not finish. The spec fields
    (estimator … targets) are None for a cell with no rows in the results; the numbers are nan and
    ``errors`` empty for a cell that did not finish. ``errors`` holds the targets the cell estimates."""

    cell: str
    status: str
    note: str = ""
    estimator: str | None = None
    window: int | None = None
    width: int | None = None
    features: str | None = None
    targets: str | None = None
    label_source: str | None = None  # None: results made before runs had a label source (the hip's)
    params: str = "{}"  # the hyperparameters the cell sets, as sorted JSON
    dataset: str = ""  # the ``[datasets.NAME]`` the cell trained and was tested on ("": the suite's own)
    seed: int | None = None  # its first trial's seed (None: no rows, or results made before they had it)
    val_trials: tuple[float, ...] = ()
    val_min: float = NAN
    val_mean: float = NAN
    val_ci: tuple[float, float] = (NAN, NAN)
    n_params: float = NAN
    train_seconds: float = NAN  # a trial's fit(), mean over the trials
    test_seconds: float = NAN  # a trial's predictions on the test and validation windows (NaN: not kept)

    @property
    def trial_seconds(self) -> float:
        """What a trial costs: its fit and its predictions (the fit alone where those were not kept)."""
        return self.train_seconds + (0.0 if np.isnan(self.test_seconds) else self.test_seconds)

    errors: dict[str, TargetErrors] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether the cell finished (only finished cells have numbers)."""
        return self.status == "ok"

    @property
    def entry(self) -> str | None:
        """What the ranking calls it: the estimator, or the cell's name where the cell sets
        hyperparameters of its own (``lstm_tuned`` beside ``lstm``) or another first seed than the
        default (``lstm_seed1``)."""
        own = self.params not in ("", "{}") or self.seed not in (None, RunSpec.seed)
        return self.cell if own else self.estimator


@dataclass(frozen=True)
class CellDocument:
    """A finished cell's run: its ``metrics.json`` and its test predictions (one row a test window)."""

    metrics: dict[str, Any]
    predictions: pd.DataFrame


#: target -> {line label: (bin centres, error σ per bin)}
BoundarySeries = dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]


def finished(rows: list[CellRow]) -> dict[str, CellRow]:
    """The finished cells by name, in the suite's order."""
    return {r.cell: r for r in rows if r.ok}


def _int(value: Any) -> int | None:
    return None if value is None or pd.isna(value) else int(value)


def _str(value: Any) -> str | None:
    return None if value is None or (isinstance(value, float) and np.isnan(value)) else str(value)


def _target_errors(part: pd.DataFrame, selected: pd.DataFrame, target: str) -> TargetErrors | None:
    target_rows = selected[selected["target"] == target]
    if target_rows.empty:
        return None
    values = dict(zip(target_rows["metric"], target_rows["value"]))
    trials = part[(part["target"] == target) & (part["metric"] == "std")]["value"].to_numpy()
    return TargetErrors(
        mean=values["mean"],
        std=values["std"],
        std_phys=values.get("std_phys", NAN),
        std_far=values.get("std_far", NAN),
        std_near=values.get("std_near", NAN),
        std_trials=tuple(trials.tolist()),
        std_ci=metrics.bootstrap_ci(trials),
        std_seen=values.get("std_seen", NAN),
        std_unseen=values.get("std_unseen", NAN),
        share_unseen=values.get("share_unseen", NAN),
        sigma={k: float(values[k]) for k in metrics.SIGMA_METRICS if k in values and np.isfinite(values[k])},
    )


def cell_row(cell: dict[str, Any], part: pd.DataFrame) -> CellRow:
    """One cell's row from its entry in ``suite.json`` and its rows of the long-form results."""
    spec: dict[str, Any] = {}
    if not part.empty:
        first = part.iloc[0]
        spec = {
            "estimator": _str(first["estimator"]),
            "window": _int(first["window"]),
            "width": _int(first["width"]),
            "features": _str(first["features"]),
            "targets": _str(first["targets"]),
            "label_source": _str(first["label"]) if "label" in part else None,
            "params": (_str(first["params"]) or "{}") if "params" in part else "{}",
            "seed": _int(part["seed"].min()) if "seed" in part else None,  # trial k's rows hold seed + k
        }
    row = CellRow(
        cell=cell["name"],
        status=cell["status"],
        note=cell.get("reason") or cell.get("error") or "",
        dataset=str(cell.get("dataset") or ""),
        **spec,
    )
    if not row.ok:
        return row
    val = part[part["metric"] == "best_val_loss"].sort_values("trial")["value"].to_numpy()
    selected = part[part["selected"] == True]  # noqa: E712 - pandas boolean mask
    errors = {t: e for t in TARGETS if (e := _target_errors(part, selected, t)) is not None}
    return replace(
        row,
        errors=errors,
        val_trials=tuple(val.tolist()),
        val_min=float(np.min(val)),
        val_mean=float(np.mean(val)),
        val_ci=metrics.bootstrap_ci(val),
        n_params=float(selected.loc[selected["metric"] == "n_params", "value"].iloc[0]),
        train_seconds=_mean_of(part, "train_seconds"),
        test_seconds=_mean_of(part, "test_seconds"),
    )


def _mean_of(part: pd.DataFrame, metric: str) -> float:
    """The mean of a per-trial number over a cell's trials (NaN where none has it)."""
    values = part.loc[part["metric"] == metric, "value"].dropna()
    return float(values.mean()) if len(values) else NAN


def cell_rows(results: pd.DataFrame, suite_doc: dict[str, Any]) -> list[CellRow]:
    """One summary row per cell of ``suite.json``, in its order, from the long-form results."""
    return [cell_row(cell, results[results["cell"] == cell["name"]]) for cell in suite_doc["cells"]]


def cell_documents(folder: Path, suite_doc: dict[str, Any]) -> dict[str, CellDocument]:
    """Each finished cell's metrics and predictions, by cell name."""
    out = {}
    for cell in suite_doc["cells"]:
        if cell["status"] == "ok":
            doc = suite_files.read_cell_run(folder, cell)
            out[cell["name"]] = CellDocument(metrics=doc["metrics"], predictions=doc["predictions"])
    return out


BOUNDARY_EDGES = np.arange(-2.0, 2.0001, 0.25)


def boundary_series(labelled: list[tuple[str, CellRow]], docs: dict[str, CellDocument]) -> BoundarySeries:
    """target -> {label: (bin centres, error σ)} over the hip-to-boundary distance, one line per
    labelled row (``report`` chooses which rows: one per estimator when there is a ranking)."""
    centres = (BOUNDARY_EDGES[:-1] + BOUNDARY_EDGES[1:]) / 2
    out: BoundarySeries = {t: {} for t in TARGETS}
    for label, row in labelled:
        frame = docs[row.cell].predictions
        for target in TARGETS:
            if f"{target}_pred" in frame:
                error = frame[f"{target}_pred"].to_numpy() - frame[f"{target}_true"].to_numpy()
                out[target][label] = (
                    centres,
                    metrics.binned_std(error, frame["boundary_dist"].to_numpy(), BOUNDARY_EDGES),
                )
    return out
