"""Reading a run folder back (``bench eval``): its ``metrics.json`` and model, checked, never trusted.

A damaged or edited file is a ``ConfigError`` in one line naming the file, never a traceback; a
model whose files do not load (a truncated npz, a pickle where tensors belong) is refused the same way.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

from walkbench.simulation import jsonio
from walkbench.simulation.errors import ConfigError, WalkbenchError
from walkbench.simulation.vocabulary import LABEL_SOURCES, TARGET_SETS

SCALING_KEYS = ("feature_mean", "feature_std", "target_mean", "target_std", "features", "targets")


def read_document(run_folder: Path) -> dict:
    """A run's ``metrics.json`` with the entries ``bench eval`` reads, of the types it reads them as."""
    path = run_folder / "metrics.json"
    document = jsonio.read(
        path, missing=f"{run_folder} is not a run folder (no metrics.json)", hint="rerun `bench run`", error=ConfigError
    )
    spec = document.get("spec") if isinstance(document, dict) else None
    scaling = document.get("scaling") if isinstance(document, dict) else None
    estimator = document.get("estimator") if isinstance(document, dict) else None
    if not (
        isinstance(spec, dict)
        and isinstance(scaling, dict)
        and isinstance(estimator, dict)
        and isinstance(estimator.get("name"), str)
        and isinstance(spec.get("window"), int)
        and not isinstance(spec.get("window"), bool)
        and isinstance(spec.get("features"), str)
        and isinstance(spec.get("targets"), str)
        and all(isinstance(scaling.get(k), list) for k in SCALING_KEYS)
    ):
        raise ConfigError(
            f"{path} is malformed (it needs spec.window/features/targets, estimator.name and "
            f"scaling {', '.join(SCALING_KEYS)}); rerun `bench run`"
        )
    if spec["targets"] not in TARGET_SETS or tuple(scaling["targets"]) != TARGET_SETS[spec["targets"]]:
        raise ConfigError(
            f"{path} is malformed: spec.targets {spec['targets']!r} names other targets than scaling.targets "
            f"{scaling['targets']}; rerun `bench run`"
        )
    if spec.get("label", "hip") not in LABEL_SOURCES:  # a run made before labels had a source used the hip's
        raise ConfigError(
            f"{path} is malformed: spec.label must be one of {', '.join(LABEL_SOURCES)}, got {spec.get('label')!r}"
        )
    n_features, n_targets = len(scaling["features"]), len(scaling["targets"])
    if (
        len(scaling["feature_mean"]) != n_features
        or len(scaling["feature_std"]) != n_features
        or len(scaling["target_mean"]) != n_targets
        or len(scaling["target_std"]) != n_targets
    ):
        raise ConfigError(
            f"{path} is malformed: its scaling statistics do not match its {n_features} features "
            f"and {n_targets} targets"
        )
    for key in ("feature_mean", "feature_std", "target_mean", "target_std"):
        if not all(_plausible(v, positive=key.endswith("std")) for v in scaling[key]):
            raise ConfigError(
                f"{path} is malformed: scaling.{key} must hold finite numbers"
                f"{' in (0, 1e12]' if key.endswith('std') else ''}; rerun `bench run`"
            )
    return document


def _plausible(value, *, positive: bool) -> bool:
    """A z-scoring statistic as the harness writes it: a finite number; a sigma in (0, 1e12]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return False
    return 0 < value <= 1e12 if positive else abs(value) <= 1e12


def feature_difference(trained: list, schema: list[dict]) -> str | None:
    """How a dataset's selected features differ from those a model was trained on; None if they match.

    ``trained`` is ``scaling.features`` (names) or, for newer runs, ``scaling.feature_schema``
    (name, group, unit entries).
    """
    names = [f["name"] for f in schema]
    trained_names = [f["name"] if isinstance(f, dict) else f for f in trained]
    if trained_names != names:
        missing = [n for n in trained_names if n not in names]
        extra = [n for n in names if n not in trained_names]
        if missing or extra:
            parts = ([f"the dataset lacks {', '.join(map(str, missing[:4]))}"] if missing else []) + (
                [f"the model was not trained on {', '.join(extra[:4])}"] if extra else []
            )
            return f"{len(names)} features against the model's {len(trained_names)}: {'; '.join(parts)}"
        first = next(k for k, (a, b) in enumerate(zip(trained_names, names)) if a != b)
        return (
            f"the same features in another order (position {first}: {names[first]} "
            f"where the model has {trained_names[first]})"
        )
    for was, now in zip(trained, schema):
        if isinstance(was, dict):
            for key in ("group", "unit"):
                if key in was and was[key] != now.get(key):
                    return f"feature {now['name']} has {key} {now.get(key)!r}, the model's had {was[key]!r}"
    return None


def load_model(cls, model_folder: Path):
    """The saved estimator; ``ConfigError`` when its files are missing, damaged or not plain arrays."""
    if not (model_folder / "estimator.json").is_file():
        raise ConfigError(f"{model_folder} holds no saved model (no estimator.json); rerun `bench run`")
    try:
        with warnings.catch_warnings():  # a library's warning about a file it refuses is not for the user
            warnings.simplefilter("ignore")
            return cls.load(model_folder)
    except WalkbenchError:
        raise
    except Exception as exc:  # noqa: BLE001 - json, numpy, torch and the estimator's own checks
        # torch's message for a refused pickle advises loading it unsafely: give only its type.
        message = "" if "weights_only" in str(exc) else str(exc).splitlines()[0][:200] if str(exc) else ""
        raise ConfigError(
            f"{model_folder} cannot be loaded ({type(exc).__name__}{': ' + message if message else ''}); "
            f"the model files are damaged or were not written by walkbench (nothing in them was run)"
        ) from None


def load_run_model(cls, run_folder: Path, document: dict):
    """The run's saved estimator, refused where the model's own record of its input (window,
    features, targets) disagrees with the run's ``metrics.json``: the model's record wins, and an
    edited document is never used to feed it windows of another length."""
    from walkbench.estimators.stream import InputShape

    estimator = load_model(cls, run_folder / "model")
    spec, scaling = document["spec"], document["scaling"]
    expected = InputShape(int(spec["window"]), len(scaling["features"]), len(scaling["targets"]))
    if estimator.input_shape_ is None:  # saved before models recorded it: the run's spec and scaling say it
        estimator.input_shape_ = expected
    elif tuple(estimator.input_shape_) != tuple(expected):
        raise ConfigError(
            f"{run_folder}/model/estimator.json says the model takes {_shape_text(estimator.input_shape_)}, but "
            f"the run's metrics.json says {_shape_text(expected)}: one of them was edited or damaged"
        )
    return estimator


def _shape_text(shape) -> str:
    window, n_features, n_targets = shape
    return f"windows of {window} samples of {n_features} features, {n_targets} target(s)"


@dataclass(frozen=True)
class RunOnData:
    """A run folder and a dataset, checked against each other (``open_run``): the run's document, its
    estimator class and the dataset's verified manifest."""

    document: dict
    cls: type
    manifest: dict

    @property
    def spec(self) -> dict:
        return self.document["spec"]

    @property
    def scaling(self) -> dict:
        return self.document["scaling"]


def open_run(run_folder: Path, data, *, manifest: dict | None = None, document: dict | None = None) -> RunOnData:
    """The checks every reader of a run on a dataset makes first (``bench eval``, ``bench stream``):
    the run's ``metrics.json`` (``document``: as ``read_document`` returned it, when the caller read it
    already), its estimator, the dataset's checksums and schema (``manifest``: what ``verify`` returned,
    likewise), and that the dataset's features for the run's group are the model's (names, order)."""
    from walkbench.simulation.dataset import verify

    from .data import select_features
    from .estimator_params import resolve_estimator

    document = document if document is not None else read_document(run_folder)
    spec, scaling = document["spec"], document["scaling"]
    cls = resolve_estimator(document["estimator"]["name"])
    manifest = manifest if manifest is not None else verify(data)
    difference = feature_difference(
        scaling.get("feature_schema") or scaling["features"], select_features(manifest, spec["features"])
    )
    if difference:
        raise ConfigError(
            f"{data} does not have the features the model was trained on (group {spec['features']}): {difference}"
        )
    return RunOnData(document, cls, manifest)
