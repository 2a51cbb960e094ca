"""``bench run``: train ``trials`` models of one estimator on the shared dataset, test them, write a run folder.

The thesis protocol (section 5.1): every trial is tested on 2,000 test windows evenly spaced over
the test walks; the run's result is the trial with the lowest validation loss; every trial's test
metrics are kept for intervals. The folder holds ``metrics.json``, ``predictions.parquet``, the
selected trial's model (``model/``) and three figures as in Fig. 5.3.

The run enters the dataset code once (``data.open_dataset``); what it measured is a
``records.RunResult``, and ``metrics.json`` is that record's document.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from walkbench.estimators import registry
from walkbench.estimators.base import BaseEstimator
from walkbench.estimators.calling import fit_estimator, hold_torch_threads, predict_with_sigma
from walkbench.estimators.stream import call_us
from walkbench.simulation import cache, jsonio, outputs
from walkbench.simulation.dataset import make_config, verify
from walkbench.simulation.errors import ConfigError, WalkbenchError
from walkbench.simulation.progress import progress_bar
from walkbench.simulation.vocabulary import free_cores

from . import metrics, timing
from .data import LABEL_SEEN, Splits, load_dataset, open_dataset, stats_of
from .estimator_params import estimator_params, resolve_estimator
from .records import EstimatorInfo, EvalResult, OnlineResult, RunResult, TrialResult
from .spec import RunSpec
from .versions import code_version

#: Draws a run's figures: ``(folder, metrics document, predictions frame, target names)``.
Figures = Callable[[Path, dict, Any, list[str]], object]

TEST_WINDOWS = 2000
VAL_WINDOWS = 4000


class Skipped(ConfigError):
    """The estimator declines this combination (its reason reaches the output)."""


class EstimatorFailed(WalkbenchError):
    """An estimator raised inside fit or predict (exit code 1: not the user's input)."""


def check_window_fits_profile(spec: RunSpec) -> None:
    """The profile's walks are known before they are made: a window longer than them is refused now."""
    config = make_config(spec.profile)
    longest = int(config.seconds * config.sim.sensors.rate_hz)
    if spec.window > longest:
        raise ConfigError(
            f"no window of {spec.window} samples in the {spec.profile} profile's walks "
            f"({config.seconds:g} s, {longest} samples at most); choose a shorter --window"
        )


def check_windows(splits: Splits, window: int) -> None:
    """``ConfigError`` when a split has no window of ``window`` samples (every walk is shorter)."""
    for split in ("train", "val", "test"):
        windows = splits[split]
        if len(windows) == 0:
            lengths = np.diff(windows.walk_starts)
            longest = int(lengths.max()) if lengths.size else 0
            raise ConfigError(
                f"no {split} window of {window} samples: the longest {split} walk has {longest} "
                f"samples; choose a shorter --window or longer walks"
            )


def _spec_key(spec: RunSpec, dataset_hash: str) -> str:
    """A run's folder name in the cache: its spec but the output folder and the device (a setting,
    as in a suite cell's key: the device a network trained on is recorded with its model)."""
    text = json.dumps(
        {"spec": {k: v for k, v in spec.to_dict().items() if k not in ("out", "device")}, "data": dataset_hash},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def finished_run(folder: Path, spec: RunSpec, dataset_hash: str, version: str) -> bool:
    """Whether ``folder`` holds an intact finished run of ``spec`` (its output folder and device
    apart, as in ``_spec_key``) on the dataset ``dataset_hash``, made by code of ``version``."""
    from .cell_check import run_is_intact

    if not run_is_intact(folder, None):
        return False
    done = RunResult.from_document(json.loads((folder / "metrics.json").read_text()))
    ignored = ("out", "device")
    as_written = json.loads(jsonio.dumps(spec.to_dict()))  # tuples as lists, as the document has them
    same_spec = {k: v for k, v in done.spec.items() if k not in ignored} == {
        k: v for k, v in as_written.items() if k not in ignored
    }
    return same_spec and done.dataset_hash == dataset_hash and done.code_version == version


def _label(cls) -> str:
    name = cls.name
    target = f"{cls.__module__}:{cls.__qualname__}"
    return name if registry.is_builtin(name) else f"plugin estimator '{name}' ({target})"


def _streaming_us(estimator, X, n: int = 100) -> float:
    """Median microseconds to predict one window at a time, as a streaming user calls it: timed as
    every latency is (``timing``), on one thread, after one untimed call."""
    one = [np.asarray(X[k % len(X)])[None] for k in range(n + 1)]
    with timing.one_thread(estimator):
        return float(np.median(call_us(estimator.predict, one, warmup=1)))


@dataclass
class _Plan:
    """What a run was checked to need before any work: its estimator class, hyperparameters (the
    flags it does not use apart) and torch threads."""

    cls: type[BaseEstimator]
    params: dict[str, Any]
    not_applicable: list[str]
    threads: int
    threads_applied: bool  # whether the thread count reaches the estimator (its header says so)


@dataclass
class _Trained:
    """A trial's model and its predictions on the test windows (``sigma`` None: it gives no σ)."""

    estimator: Any
    prediction: np.ndarray
    sigma: np.ndarray | None


def run(
    spec: RunSpec,
    *,
    progress: bool = False,
    log: Callable[..., object] = print,
    figures: Figures | None = None,
    force: bool = False,
) -> Path:
    """Run ``spec`` and return its run folder. ``figures`` draws the run's figures into the folder
    before it is published (the CLI passes the report package's; the harness draws nothing itself).
    A run folder that already holds this spec's finished run, on the same data by the same code, is
    reused as it is unless ``force``."""
    plan = _plan(spec)
    log(
        f"bench run: {spec.estimator}, window {spec.window}, features {spec.features}, "
        f"targets {spec.targets}, {spec.trials} trial(s), profile {spec.profile}"
        + (f", {plan.threads} thread(s)" if plan.threads_applied else "")
    )  # once the flags are checked, before the dataset is made or read
    dataset = open_dataset(spec, progress=progress)  # made or checked, then its window sets
    check_windows(dataset.splits, spec.window)
    out = (
        Path(spec.out)
        if spec.out
        else cache.cache_root() / "runs" / f"{spec.estimator}-{_spec_key(spec, dataset.hash)}"
    )
    outputs.claim(out, outputs.RUN)
    if not force and finished_run(out, spec, dataset.hash, code_version(plan.cls)):
        log(
            f"bench run: {out} holds this run, finished on the same data by the same code: "
            "reused (--force trains again)"
        )
        return out
    test = dataset.splits.test.evenly_spaced(TEST_WINDOWS)
    trials, models = _train_trials(spec, plan, dataset.splits, test, progress=progress, log=log)
    best = metrics.select_trial([t.best_val_loss for t in trials])
    result = _result(spec, plan, dataset, test, trials, best, models[best], log)
    chosen = models[best]
    _write_run(out, result.to_document(), chosen.estimator, chosen.prediction, chosen.sigma, test, figures)
    return out


def _plan(spec: RunSpec) -> _Plan:
    """Every check a run makes before any data is made or any model trained: the spec, the output
    location, the estimator and its hyperparameters, whether it takes this combination, the window."""
    if not isinstance(spec, RunSpec):
        raise ConfigError(f"run takes a RunSpec, got {type(spec).__name__} ({spec!r:.60})")
    spec.validate()
    if spec.out:
        outputs.claim(spec.out, outputs.RUN)
    else:
        outputs.check_location(cache.cache_root() / "runs", "the run cache")
    cls = resolve_estimator(spec.estimator)
    params, not_applicable = estimator_params(cls, spec)
    skipped, reason = cls(**params).skip(spec.to_dict())
    if skipped:
        raise Skipped(f"{spec.estimator} skips this combination: {reason}")
    if spec.data is None:
        check_window_fits_profile(spec)
    # Torch threads: --threads, else the cores idle now (two threads on a busy 2-core machine made
    # training many times slower). A plugin without a threads parameter keeps torch's own unless told.
    threads = spec.threads if spec.threads is not None else free_cores()
    if "threads" in cls.param_names() and "threads" not in params:
        params["threads"] = threads
    applied = "threads" in cls.param_names() or spec.threads is not None
    return _Plan(cls, params, not_applicable, threads, applied)


def _train_trials(
    spec: RunSpec, plan: _Plan, splits: Splits, test, *, progress: bool, log: Callable[..., object]
) -> tuple[list[TrialResult], list[_Trained]]:
    """Every trial of the run, one seed each: fitted, then tested on ``test`` and the validation check."""
    cls = plan.cls
    val_check = splits.val.evenly_spaced(VAL_WINDOWS)
    if spec.threads is not None and "threads" not in cls.param_names():
        hold_torch_threads(spec.threads)
    fit_progress = progress_bar if progress else False  # a bar on a terminal, plain lines elsewhere
    trials, models = [], []
    for k in range(spec.trials):
        seed = spec.seed + k
        estimator = cls(**{**plan.params, **({"seed": seed} if "seed" in cls.param_names() else {})})
        trial, trained = _one_trial(spec, estimator, seed, splits, test, val_check, fit_progress, f"trial {k + 1}")
        trials.append(trial)
        models.append(trained)
        log(
            f"  trial {k + 1}/{spec.trials}: seed {trial.seed}, val loss {trial.best_val_loss:.4f}, "
            f"fit {trial.train_seconds:.1f} s, predicting {len(test)} test and {len(val_check)} validation "
            f"windows {trial.test_seconds:.1f} s"
        )
    return trials, models


def _one_trial(
    spec: RunSpec, estimator, seed: int, splits: Splits, test, val_check, fit_progress, name: str
) -> tuple[TrialResult, _Trained]:
    """One trial: ``estimator`` fitted, its test predictions and σ, and what its record holds."""
    label = _label(type(estimator))
    start = time.perf_counter()
    try:
        fit_estimator(estimator, splits.train, splits.val, progress=fit_progress)
        train_seconds = time.perf_counter() - start
        prediction, sigma = predict_with_sigma(estimator, test.X)
        val_prediction = np.asarray(estimator.predict(val_check.X), dtype=np.float64)
        test_seconds = time.perf_counter() - start - train_seconds
    except WalkbenchError:
        raise
    except Exception as exc:
        raise EstimatorFailed(f"{label} failed in {name}: {type(exc).__name__}: {exc}") from exc
    if prediction.shape != test.y.shape or not np.isfinite(prediction).all():
        raise EstimatorFailed(f"{label} predicted shape {prediction.shape} (want {test.y.shape}) or non-finite values")
    history = estimator.history_ or {}  # the attributes read here are declared on BaseEstimator
    val_last = metrics.last_step_loss(val_prediction, val_check.y)
    best_val = estimator.best_val_loss_
    trial = TrialResult(
        seed=seed,
        epochs=len(history.get("val_loss", [])) if type(estimator).trains_in_epochs else None,
        best_epoch=history.get("best_epoch"),
        best_val_loss=float(best_val) if best_val is not None else val_last,
        val_loss_last_step=val_last,
        train_seconds=round(train_seconds, 3),
        test_seconds=round(test_seconds, 3),
        epoch_train_seconds=history.get("train_seconds"),
        history={key: history[key] for key in ("train_loss", "val_loss") if key in history},
        test=_test_metrics(prediction, test, spec.label_source, sigma),
    )
    return trial, _Trained(estimator, prediction, sigma)


def _result(
    spec: RunSpec, plan: _Plan, dataset, test, trials: list[TrialResult], best: int, chosen: _Trained, log
) -> RunResult:
    """The run's record: the selected trial's model streamed online and timed, beside every trial."""
    estimator, cls = chosen.estimator, plan.cls
    walks = len(dataset.splits.test.walk_starts) - 1
    log(f"  online: trial {best + 1}'s model streamed over the {walks} test walk(s), a sample at a time")
    start = time.perf_counter()
    timed = timing.conditions()  # latencies are timed from here on (one thread each)
    online, online_note = _online(estimator, dataset.splits.test, _label(cls), spec.label_source)
    log(f"  online: {time.perf_counter() - start:.1f} s")
    observability = unobservable(test, spec.label_source)
    return RunResult(
        spec=spec.to_dict(),
        dataset_hash=dataset.hash,
        dataset=str(dataset.folder),
        estimator=EstimatorInfo(
            name=spec.estimator,
            target=f"{cls.__module__}:{cls.__qualname__}",
            params={**estimator.get_params()},
            not_applicable=plan.not_applicable,
        ),
        n_params=estimator.n_params_,
        n_params_counting=estimator.n_params_counting if estimator.n_params_ else None,
        trials=tuple(trials),
        selected_trial=best,
        n_test=len(test),
        predict_us_per_window=round(_streaming_us(estimator, test.X), 1),
        timing=timed.to_document(),
        scaling=stats_of(dataset.splits.train),
        code_version=code_version(cls),
        notes={
            **null_notes(trials[best].test, observability=observability, sigma=no_sigma(chosen.sigma)),
            **online_note,
        },
        online=online,
    )


def _online(estimator, test, label: str, label_source: str) -> tuple[OnlineResult | None, dict[str, str]]:
    """The selected model streamed over every test walk (``online_measure``) against the labels of
    ``label_source``; a streamer that raises leaves ``online`` null with the reason in the notes
    (``label`` names the estimator there) instead of failing the run."""
    from . import online_measure

    try:
        return online_measure.measure(estimator, test, label_source), {}
    except WalkbenchError:
        raise
    except Exception as exc:
        return None, {"online": f"{label} could not stream: {type(exc).__name__}: {exc}"}


def no_sigma(sigma: np.ndarray | None) -> str | None:
    """Why the sigma metrics have no value (``None``: they have one)."""
    if sigma is None:
        return SIGMA_NONE
    if not (np.isfinite(sigma).all() and (sigma > 0).all()):
        return SIGMA_INVALID
    return None


#: Why the sigma metrics are null for an estimator without a sigma, or with one that is not usable.
SIGMA_NONE = (
    "the estimator gives no predictive sigma (predict(X, return_std=True) raised NotImplementedError, or "
    "gave no (mean, std) pair of the predictions' shape)"
)
SIGMA_INVALID = "the estimator's predictive sigma was not finite and positive on every test window"


def _test_metrics(prediction: np.ndarray, test, label_source: str = "hip", sigma: np.ndarray | None = None) -> dict:
    boundary = test.meta["boundary_dist"][test.ends]
    seen = test.meta[LABEL_SEEN][test.ends] if unobservable(test, label_source) is None else None
    return {
        name: metrics.target_metrics(
            prediction[:, k],
            test.y[:, k],
            float(test.target_std[k]),
            boundary,
            seen,
            None if sigma is None else sigma[:, k],
        )
        for k, name in enumerate(test.target_names)
    }


#: Why a metric can have no value (it is written as null, with this reason in ``notes``).
NULL_REASONS = {
    "std_near": f"no test window within {metrics.NEAR_BOUNDARY_M} m of a segment boundary",
    "std_far": f"no test window farther than {metrics.NEAR_BOUNDARY_M} m from a segment boundary",
    "share_near": "no test window",
    "std_seen": "no test window whose label was seen at its last sample",
    "std_unseen": "no test window whose label was unseen at its last sample",
    "share_unseen": "no test window",
}
#: Why the observability metrics have no value on a dataset that does not say what was seen.
NO_LABEL_SEEN = f"the dataset has no {LABEL_SEEN} column (made by an older walkbench)"
#: Why they have none for a run on the stance foot's labels.
STANCE_ALWAYS_SEEN = (
    f"{LABEL_SEEN} says whether the hip's label could be sensed; a stance label (the segment under the "
    "stance foot) always can"
)


def unobservable(test, label_source: str) -> str | None:
    """Why the observability metrics (seen / unseen labels) cannot be computed for this test split
    and label source, or None when they can."""
    if label_source == "stance":
        return STANCE_ALWAYS_SEEN
    if LABEL_SEEN not in test.meta:
        return NO_LABEL_SEEN
    return None


def null_notes(test: dict, *, observability: str | None = None, sigma: str | None = None) -> dict[str, str]:
    """``target.metric`` -> reason, for every metric without a finite value (JSON has no NaN);
    ``observability``: why the seen / unseen metrics could not be computed (``unobservable``), if so;
    ``sigma``: why the sigma metrics could not (``no_sigma``)."""
    notes = {}
    for target, values in test.items():
        for key, value in values.items():
            if value is None or not np.isfinite(value):
                base = key.removesuffix("_phys")
                reason = observability if key in metrics.OBSERVABILITY else None
                reason = sigma if key in metrics.SIGMA_METRICS else reason
                notes[f"{target}.{key}"] = reason or NULL_REASONS.get(base, "not computable on these windows")
    return notes


def predictions_frame(prediction: np.ndarray, test, sigma: np.ndarray | None = None):
    """The test windows' predictions, one row a window; with the estimator's predictive σ
    (``<target>_sigma`` and ``<target>_sigma_phys``) where it has one."""
    import pandas as pd

    columns = {
        "episode": test.meta["episode"][test.ends],
        "t": test.meta["t"][test.ends],
        "boundary_dist": test.meta["boundary_dist"][test.ends],
    }
    for k, name in enumerate(test.target_names):
        scale, offset = float(test.target_std[k]), float(test.target_mean[k])
        columns[f"{name}_true"] = test.y[:, k].astype(np.float64)
        columns[f"{name}_pred"] = prediction[:, k]
        columns[f"{name}_true_phys"] = test.y[:, k] * scale + offset
        columns[f"{name}_pred_phys"] = prediction[:, k] * scale + offset
        if sigma is not None:
            columns[f"{name}_sigma"] = sigma[:, k]
            columns[f"{name}_sigma_phys"] = sigma[:, k] * scale
    return pd.DataFrame(columns)


def _write_run(out: Path, document: dict, estimator, prediction, sigma, test, figures: Figures | None) -> None:
    """Write into a staging folder and rename: a failed run leaves nothing that looks complete.

    An earlier run folder at ``out`` is replaced only if walkbench wrote it (checked again here: the
    folder may have changed while the run trained); it is moved aside first, put back if the
    rename fails, and emptied of what walkbench wrote last, its walk folders and anything else
    moving into the new one (``walkbench.simulation.atomic.atomic_folder``).
    """
    from walkbench.simulation.atomic import atomic_folder

    with atomic_folder(out, kind=outputs.RUN) as staging:
        estimator.save(staging / "model")
        frame = predictions_frame(prediction, test, sigma)
        frame.to_parquet(staging / "predictions.parquet", index=False)
        if figures is not None:
            figures(staging, document, frame, list(test.target_names))
        jsonio.write(staging / "metrics.json", document)


def evaluate(run_folder: str | os.PathLike, data: str | os.PathLike, *, log: Callable[..., object] = print) -> dict:
    """``bench eval``: test a run's saved model on another dataset's test split.

    Everything is checked before the model predicts: the run's files, the dataset (checksums and
    schema), that the dataset's features for the run's feature group are the model's (names, order,
    groups), and that its test walks hold at least one window.
    """
    from .run_folder import read_document

    run_folder = Path(run_folder)
    document = read_document(run_folder)  # a folder that is not a run is refused before anything else
    outputs.check_location(run_folder, "run folder")  # the result is written into it: check first
    resolve_estimator(document["estimator"]["name"])  # an estimator no longer installed: said before the data
    manifest = verify(data)
    target = run_folder / f"eval-{manifest['hash'][:12]}.json"
    if not outputs.may_write(run_folder, target.name):
        raise ConfigError(
            f"{target} is not a result walkbench wrote there (or the run folder has no record of what it "
            "wrote); move it away first"
        )
    opened = open_test(run_folder, data, manifest=manifest, document=document)
    tested = test_model(opened)
    result = EvalResult(str(run_folder), str(data), opened.data_hash, len(opened.test), tested.metrics, tested.notes)
    jsonio.write(target, result.to_document())
    outputs.record(run_folder, outputs.RUN, target)
    return {**result.to_document(), "written": str(target)}


@dataclass(frozen=True)
class OpenedTest:
    """A run's saved model and the test windows of a dataset, z-scored with the run's statistics."""

    estimator: Any
    test: Any  # a WindowSet of TEST_WINDOWS evenly spaced test windows
    label_source: str
    data_hash: str
    run_folder: Path


@dataclass(frozen=True)
class TestedModel:
    """What a model did on test windows: its predictions, sigma (None: none), metrics and null notes."""

    prediction: np.ndarray
    sigma: np.ndarray | None
    metrics: dict
    notes: dict[str, str]


def open_test(
    run_folder: Path, data: str | os.PathLike, *, manifest: dict | None = None, document: dict | None = None
) -> OpenedTest:
    """The run's model and ``data``'s test windows, every check made before anything predicts: the
    run's files, the dataset's checksums and schema (``manifest``: what ``verify(data)`` returned,
    when the caller checked it already; ``document``: the run's ``metrics.json`` as
    ``read_document`` returned it, likewise), that its features for the run's group are the model's
    (names, order, groups), and that its test walks hold at least one window."""
    from .run_folder import load_run_model, open_run

    opened = open_run(run_folder, data, manifest=manifest, document=document)
    spec, scaling, manifest = opened.spec, opened.scaling, opened.manifest
    estimator = load_run_model(opened.cls, run_folder, opened.document)
    selection = {
        "window": spec["window"],
        "features": spec["features"],
        "targets": spec["targets"],
        "label_source": spec.get("label", "hip"),  # a run made before labels had a source used the hip's
    }
    # The manifest ``verify`` read above is passed on, not read again.
    splits = load_dataset(data, **selection, stats=scaling, manifest=manifest).splits
    test = splits.test.evenly_spaced(TEST_WINDOWS)
    if len(test) == 0:
        raise ConfigError(f"{data} has no test window of {spec['window']} samples (its test walks are shorter)")
    return OpenedTest(estimator, test, selection["label_source"], str(manifest["hash"]), run_folder)


def test_model(opened: OpenedTest, test=None) -> TestedModel:
    """The opened model on its test windows (or on ``test``, the same windows changed: a sensor shift)."""
    test = opened.test if test is None else test
    prediction, sigma = predict_with_sigma(opened.estimator, test.X)
    if prediction.shape != test.y.shape or not np.isfinite(prediction).all():
        raise ConfigError(
            f"{opened.run_folder}/model predicted shape {prediction.shape} (want {test.y.shape}) or "
            f"non-finite values: the model files are damaged"
        )
    measured = _test_metrics(prediction, test, opened.label_source, sigma)
    notes = null_notes(measured, observability=unobservable(test, opened.label_source), sigma=no_sigma(sigma))
    return TestedModel(prediction, sigma, measured, notes)
