"""The records a run and a suite produce, typed: what ``metrics.json``, ``cell.json`` and the rows of
``results.parquet`` hold, declared once instead of rebuilt as dicts where they are written and read.

Each record's ``to_document()`` writes exactly the keys (and their order) of its file, and
``from_document()`` reads one back. A metric without a value is NaN in memory and ``null`` in the
JSON (``walkbench.simulation.jsonio`` writes it), and ``None`` once read back.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .spec import RunSpec

#: A target's test metrics by name (``metrics.target_metrics``): mean, std, ..., share_near.
TargetMetrics = dict[str, float | None]
#: ``RunSpec`` fields that are not columns of ``results.parquet`` (params is, as sorted JSON).
NOT_RESULT_COLUMNS = ("params", "out", "data", "threads", "device")
#: The per-trial numbers ``results.parquet`` has a row for (besides the test metrics).
TRIAL_METRICS = ("best_val_loss", "val_loss_last_step", "train_seconds", "test_seconds", "epochs")


@dataclass(frozen=True)
class TrialResult:
    """One trained and tested model of a run (an entry of ``metrics.json``'s ``trials``)."""

    seed: int
    epochs: int | None  # epochs trained (None: the estimator does not train in epochs)
    best_epoch: int | None
    best_val_loss: float  # the estimator's own, or the last-step loss where it reports none
    val_loss_last_step: float  # MSE of the last step on the validation windows
    train_seconds: float  # in fit()
    test_seconds: float | None  # predicting the test and validation windows (None: made before it was kept)
    epoch_train_seconds: list[float] | None
    history: dict[str, list[float]]  # train_loss, val_loss by epoch, where the estimator keeps them
    test: dict[str, TargetMetrics]  # by target name

    def to_document(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_document(cls, document: Mapping[str, Any]) -> TrialResult:
        return cls(**_field_values(cls, document))


@dataclass(frozen=True)
class EstimatorInfo:
    """Which estimator a run trained, with what hyperparameters, and the spec flags it ignores."""

    name: str
    target: str  # ``module:qualname`` (``class`` in the document)
    params: dict[str, Any]
    not_applicable: list[str]

    def to_document(self) -> dict[str, Any]:
        return {"name": self.name, "class": self.target, "params": self.params, "not_applicable": self.not_applicable}

    @classmethod
    def from_document(cls, document: Mapping[str, Any]) -> EstimatorInfo:
        return cls(
            name=document["name"],
            target=document.get("class", ""),
            params=dict(document.get("params") or {}),
            not_applicable=list(document.get("not_applicable") or []),
        )


@dataclass(frozen=True)
class OnlineMode:
    """One streaming mode of the selected model on the test walks (``metrics.json``'s ``online.MODE``).

    ``latency_us``: ``p50``/``p99`` of one ``update`` on one thread (µs; never gated, times vary by
    machine). ``detection_delay_s``: per target, ``online.DetectionDelays``' document. ``std``: per
    target, the normalised error sigma of the dense estimates where finite. ``std_by_time_since_boundary``:
    ``edges_s`` and, per target, the sigma in each bin of time since the last boundary.
    """

    latency_us: dict[str, float | None]
    detection_delay_s: dict[str, dict[str, float | int | None]]
    std: dict[str, float | None]
    std_by_time_since_boundary: dict[str, list[float | None]]
    #: Per target, the share of the dense estimates whose truth lies in mu +- 1.96 sigma (None: the
    #: mode gives no sigma; empty in a document written before runs measured it).
    coverage_95: dict[str, float | None] = field(default_factory=dict)

    def to_document(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_document(cls, document: Mapping[str, Any]) -> OnlineMode:
        return cls(**{f.name: dict(document.get(f.name) or {}) for f in dataclasses.fields(cls)})


@dataclass(frozen=True)
class OnlineResult:
    """The selected model streamed over the test walks, in each of its ``stream_modes``; ``budget_us``
    is one sample's time at 30 Hz, what a latency is set against."""

    modes: tuple[str, ...]
    by_mode: dict[str, OnlineMode]
    budget_us: float

    def to_document(self) -> dict[str, Any]:
        return {
            "modes": list(self.modes),
            "budget_us": self.budget_us,
            **{mode: self.by_mode[mode].to_document() for mode in self.modes},
        }

    @classmethod
    def from_document(cls, document: Mapping[str, Any]) -> OnlineResult:
        modes = tuple(document.get("modes") or ())
        by_mode = {m: OnlineMode.from_document(document[m]) for m in modes if isinstance(document.get(m), Mapping)}
        return cls(
            modes=tuple(m for m in modes if m in by_mode),
            by_mode=by_mode,
            budget_us=float(document.get("budget_us") or "nan"),
        )


@dataclass(frozen=True)
class RunResult:
    """What ``bench run`` measured: the document ``metrics.json`` holds.

    ``spec`` is the run's spec as a dict (``RunSpec.to_dict()``) so that a document written by
    another version reads back; ``test`` and ``notes`` are the selected trial's; ``online`` the
    selected model streamed over the test walks (None: not measured, or its streamer raised, the
    reason in ``notes["online"]``).
    """

    spec: dict[str, Any]
    dataset_hash: str
    dataset: str
    estimator: EstimatorInfo
    n_params: int | None
    trials: tuple[TrialResult, ...]
    selected_trial: int
    n_test: int
    predict_us_per_window: float
    scaling: dict[str, Any]  # the training split's z-scoring statistics (``data.stats_of``)
    code_version: str
    notes: dict[str, str]  # ``target.metric`` -> why it has no value
    n_params_counting: str | None = field(default=None)
    online: OnlineResult | None = field(default=None)
    #: Under what the latencies were timed (``timing.Conditions``' document; None: before it was kept).
    timing: dict[str, Any] | None = field(default=None)

    @property
    def test(self) -> dict[str, TargetMetrics]:
        return self.trials[self.selected_trial].test

    @property
    def selected(self) -> TrialResult:
        return self.trials[self.selected_trial]

    def run_spec(self) -> RunSpec:
        """The spec as a ``RunSpec`` (a field this version does not know is left out)."""
        return RunSpec.from_dict(self.spec)

    def to_document(self) -> dict[str, Any]:
        return {
            "spec": {**self.spec, "dataset_hash": self.dataset_hash, "dataset": self.dataset},
            "estimator": self.estimator.to_document(),
            "n_params": self.n_params,
            "n_params_counting": self.n_params_counting,
            "trials": [t.to_document() for t in self.trials],
            "selected_trial": self.selected_trial,
            "test": self.test,
            "n_test": self.n_test,
            "predict_us_per_window": self.predict_us_per_window,
            "timing": self.timing,
            "scaling": self.scaling,
            "code_version": self.code_version,
            "notes": self.notes,
            "online": self.online.to_document() if self.online is not None else None,
        }

    @classmethod
    def from_document(cls, document: Mapping[str, Any]) -> RunResult:
        """A ``metrics.json`` read back (``KeyError``/``TypeError`` where an entry it needs is missing)."""
        spec = dict(document["spec"])
        dataset_hash, dataset = spec.pop("dataset_hash", ""), spec.pop("dataset", "")
        return cls(
            spec=spec,
            dataset_hash=dataset_hash,
            dataset=dataset,
            estimator=EstimatorInfo.from_document(document["estimator"]),
            n_params=document["n_params"],
            n_params_counting=document.get("n_params_counting"),
            trials=tuple(TrialResult.from_document(t) for t in document["trials"]),
            selected_trial=document["selected_trial"],
            n_test=document["n_test"],
            predict_us_per_window=document.get("predict_us_per_window", math.nan),
            scaling=dict(document.get("scaling") or {}),
            code_version=document.get("code_version", ""),
            notes=dict(document.get("notes") or {}),
            online=OnlineResult.from_document(document["online"]) if document.get("online") else None,
            timing=document.get("timing"),
        )


@dataclass(frozen=True)
class EvalResult:
    """What ``bench eval`` measured: a run's saved model tested on another dataset (``eval-HASH.json``)."""

    run: str
    data: str
    dataset_hash: str
    n_test: int
    test: dict[str, TargetMetrics]
    notes: dict[str, str]

    def to_document(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


#: A cell's outcome: ran (``ok``), declined by the estimator (``skipped``) or raised (``failed``).
CELL_STATUSES = ("ok", "skipped", "failed")


@dataclass(frozen=True)
class CellRecord:
    """One suite cell's outcome: the document ``cells/KEY/cell.json`` holds (entries that are None are
    left out: a ``reason`` only for a skipped cell, ``error`` and ``traceback`` for a failed one,
    ``files`` for one that ran)."""

    name: str
    spec: dict[str, Any]  # ``RunSpec.to_dict()``
    key: str  # the cell's folder name (``suite_runner.cell_key``)
    status: str  # one of CELL_STATUSES
    reason: str | None = None
    error: str | None = None
    traceback: str | None = None
    seconds: float | None = None
    files: dict[str, str] | None = None  # sha256 of the run's files, by path inside the run folder

    def to_document(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if getattr(self, f.name) is not None}

    def summary(self) -> dict[str, Any]:
        """The entry ``suite.json`` lists for the cell (every key, None where it has no value)."""
        return {k: getattr(self, k) for k in ("name", "key", "status", "reason", "error", "seconds")}

    @classmethod
    def from_document(cls, document: Mapping[str, Any]) -> CellRecord:
        return cls(**_field_values(cls, document))


@dataclass(frozen=True)
class ResultRow:
    """One row of ``results.parquet``: a cell x trial x target x metric (long form).

    ``spec`` holds the cell's spec columns (``spec_columns``); a cell that did not run has one row
    with trial -1 and no metric; ``selected`` (whether the trial is the run's result) is left out there.
    """

    cell: str
    status: str
    spec: dict[str, Any]
    trial: int = -1
    selected: bool | None = None
    target: str | None = None
    metric: str | None = None
    value: float = math.nan

    def to_row(self) -> dict[str, Any]:
        """The row as the frame's columns: cell, status, the spec, trial, [selected], target, metric, value."""
        selected = {} if self.selected is None else {"selected": self.selected}
        return {
            "cell": self.cell,
            "status": self.status,
            **self.spec,
            "trial": self.trial,
            **selected,
            "target": self.target,
            "metric": self.metric,
            "value": self.value,
        }


def spec_columns(spec: Mapping[str, Any], **override: Any) -> dict[str, Any]:
    """A spec's ``results.parquet`` columns: its fields less ``NOT_RESULT_COLUMNS``, then params as
    sorted JSON; ``override`` replaces values in place (a trial's own seed)."""
    columns = {k: v for k, v in spec.items() if k not in NOT_RESULT_COLUMNS}
    columns["params"] = json.dumps(spec.get("params", {}), sort_keys=True)
    for key, value in override.items():
        columns[key] = value
    return columns


def _value(value: float | int | None) -> float:
    return math.nan if value is None else float(value)


def result_rows(cell: CellRecord, result: RunResult | None) -> list[ResultRow]:
    """A cell's rows: one per trial x number (``TRIAL_METRICS``, n_params, each target's test metrics),
    or one empty row for a cell that did not run (``result`` is then None)."""
    base = spec_columns(cell.spec)
    if result is None:
        return [ResultRow(cell.name, cell.status, base)]
    rows = []
    for k, trial in enumerate(result.trials):
        spec, selected = spec_columns(cell.spec, seed=trial.seed), k == result.selected_trial
        numbers: list[tuple[str | None, str, float | int | None]] = [
            *((None, metric, getattr(trial, metric)) for metric in TRIAL_METRICS),
            (None, "n_params", result.n_params),
            *((target, metric, value) for target, values in trial.test.items() for metric, value in values.items()),
        ]
        rows += [
            ResultRow(cell.name, cell.status, spec, k, selected, target, metric, _value(value))
            for target, metric, value in numbers
        ]
    return rows


def _field_values(cls: type, document: Mapping[str, Any]) -> dict[str, Any]:
    """A record's fields from a document, None for each one it lacks."""
    return {f.name: document.get(f.name) for f in dataclasses.fields(cls)}
