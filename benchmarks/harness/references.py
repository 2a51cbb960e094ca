"""Reference numbers a suite's dataset sets, whatever the estimators: the floor that label timing sets
and the spread of the labels an evaluation set holds.

**Oracle rules.** The hip's label switches when the hip crosses a boundary, a moment the sensors
cannot pin down within a step. Each rule below predicts the hip's label from the simulator's truth that
the sensors could reveal (which segments the soles touch, and their labels), never looking ahead; its
error is what any estimator fed this stream keeps near a boundary even were it perfect elsewhere:

- ``stance``: the label of the segment under the stance foot (the dataset's stance labels).
- ``last_touched``: the label of the segment a sole touched last, of the hip's segment and the one it
  left: the hip's label once a sole has touched its segment since the hip entered it (``label_seen``),
  before that the label of the segment behind.
- ``pattern``: the best causal rule from the same truth and the terrain's known structure (chunks of
  slope m1, 0, -m1; stiffness drawn anew a segment): once seen, the hip's label; before that, the
  slope the pattern gives (0 after m1; -m1 after the flat segment; the training mean after -m1, a new
  draw) and the training mean stiffness (a new draw has no better guess in mean square).

Each rule is scored as the runs are: on the last samples of ``TEST_WINDOWS`` evenly spaced test
windows of the ``WINDOW``-sample windows, normalised by the training labels' σ, overall and far from
and near a boundary (``metrics.target_metrics``).

**Label spread.** The mean-label loss of a split (the mean square of its labels z-scored by the
training statistics: what predicting the training mean scores) and the root-mean-square deviation
from the training mean it implies, per target: the thesis quotes its validation set's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from walkbench.simulation import jsonio, outputs
from walkbench.simulation.dataset import SPLITS, load_manifest, load_split
from walkbench.simulation.vocabulary import TARGETS, label_columns

from .metrics import target_metrics
from .runner import TEST_WINDOWS
from .spec import RunSpec

#: The suite folder's file of reference numbers.
REFERENCES = "references.json"
RULES = ("stance", "last_touched", "pattern")
#: The window whose test windows' last samples the rules are scored on (the thesis's).
WINDOW = RunSpec(estimator="-").window
#: The position of a segment in its chunk: the terrain starts with a chunk's m1 segment.
CHUNK = 3


def segment_labels(frame: pd.DataFrame, column: str) -> dict[tuple[int, int], float]:
    """(walk, segment) -> the hip label of that segment, from the samples whose hip was over it."""
    grouped = frame.groupby(["episode", "segment"], sort=False)[column].first()
    return {(int(w), int(s)): float(v) for (w, s), v in grouped.items()}


def label_behind(
    walk: np.ndarray, segment: np.ndarray, labels: dict[tuple[int, int], float], offset: int, default: float
) -> np.ndarray:
    """At each sample, the label of the segment ``offset`` behind the hip's (``default`` where the walk
    never had its hip over it)."""
    return np.array([labels.get((int(w), int(s) - offset), default) for w, s in zip(walk, segment)])


def rule_predictions(frame: pd.DataFrame, train_mean: dict[str, float]) -> dict[str, dict[str, np.ndarray]]:
    """rule -> target -> the rule's prediction of the hip label at every sample of ``frame`` (physical
    units); ``train_mean`` is the training labels' mean a target, the guess for a new draw. Empty for a
    dataset made before datasets said whether a label was seen (format 1: no ``label_seen``, no stance
    labels)."""
    if "label_seen" not in frame or not set(label_columns("stance").values()) <= set(frame.columns):
        return {}
    walk = frame["episode"].to_numpy()
    segment = frame["segment"].to_numpy().astype(np.int64)
    seen = frame["label_seen"].to_numpy().astype(bool)
    hip, stance = label_columns("hip"), label_columns("stance")
    out: dict[str, dict[str, np.ndarray]] = {rule: {} for rule in RULES}
    for target in TARGETS:
        truth = frame[hip[target]].to_numpy(np.float64)
        labels = segment_labels(frame, hip[target])
        mean = train_mean[target]
        behind = label_behind(walk, segment, labels, 1, mean)
        out["stance"][target] = frame[stance[target]].to_numpy(np.float64)
        out["last_touched"][target] = np.where(seen, truth, behind)
        if target == "slope":
            position = segment % CHUNK
            chunk_start = -label_behind(walk, segment, labels, 2, mean)  # -m1, two segments back
            guess = np.where(position == 1, 0.0, np.where(position == 2, chunk_start, mean))
        else:
            guess = np.full(len(frame), mean)
        out["pattern"][target] = np.where(seen, truth, guess)
    return out


def _label_stats(train) -> tuple[dict[str, float], dict[str, float]]:
    """The training labels' mean and σ (population) a target, physical units: a run's z-scoring."""
    hip = label_columns("hip")
    mean = {t: float(train[hip[t]].mean()) for t in TARGETS}
    sigma = {t: float(train[hip[t]].std(ddof=0)) for t in TARGETS}
    return mean, sigma


def _splits(folder: Path, frames: dict | None) -> dict:
    return frames if frames is not None else {split: load_split(folder, split) for split in SPLITS}


def rule_metrics(
    folder: Path, window: int = WINDOW, frames: dict | None = None
) -> dict[str, dict[str, dict[str, float]]]:
    """rule -> target -> ``target_metrics`` of the rule on the dataset's test windows (see the module);
    ``frames``: the dataset's splits when the caller has read them already."""
    from .data import load_dataset

    frames = _splits(folder, frames)
    mean, scale = _label_stats(frames["train"])
    test, hip = frames["test"], label_columns("hip")
    ends = load_dataset(folder, window=window, frames=frames).splits.test.evenly_spaced(TEST_WINDOWS).ends
    predicted = rule_predictions(test, mean)  # over whole walks: a rule reads the segments behind
    rows = test.iloc[ends]
    out: dict[str, dict[str, dict[str, float]]] = {}
    for rule, by_target in predicted.items():
        out[rule] = {}
        for target, prediction in by_target.items():
            truth = rows[hip[target]].to_numpy(np.float64)
            out[rule][target] = target_metrics(
                (prediction[ends] - mean[target]) / scale[target],
                (truth - mean[target]) / scale[target],
                scale[target],
                rows["boundary_dist"].to_numpy(),
            )
    return out


def label_spread(folder: Path, frames: dict | None = None) -> dict[str, dict[str, dict[str, float]]]:
    """split -> target -> ``mean_label_loss`` and the ``rms_phys`` deviation from the training mean it
    implies, with the training labels' ``sigma_phys``, for the validation and test splits."""
    frames = _splits(folder, frames)
    mean, sigma = _label_stats(frames["train"])
    hip = label_columns("hip")
    out: dict[str, dict[str, dict[str, float]]] = {}
    for split in ("val", "test"):
        out[split] = {}
        for target in TARGETS:
            z = (frames[split][hip[target]].to_numpy(np.float64) - mean[target]) / sigma[target]
            loss = float(np.mean(z**2))
            out[split][target] = {
                "mean_label_loss": loss,
                "rms_phys": float(np.sqrt(loss) * sigma[target]),
                "sigma_phys": sigma[target],
            }
    return out


def write_references(suite_folder: Path, dataset: Path) -> Path:
    """``references.json`` of the suite's dataset: the oracle rules and the label spread."""
    frames = _splits(dataset, None)  # each split read once, for both
    document = {
        "dataset": str(dataset),
        "dataset_hash": str(load_manifest(dataset)["hash"]),
        "window": WINDOW,
        "n_test": TEST_WINDOWS,
        "rules": rule_metrics(dataset, frames=frames),
        "label_spread": label_spread(dataset, frames=frames),
    }
    path = suite_folder / REFERENCES
    jsonio.write(path, document)
    outputs.record(suite_folder, outputs.SUITE, REFERENCES)
    return path
