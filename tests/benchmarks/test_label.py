"""The ``label`` option (hip or stance) and the observability metrics (std_seen / std_unseen / share_unseen)."""

import numpy as np
import pandas as pd
import pytest

import walkbench
from walkbench.harness import metrics, runner
from walkbench.harness.data import load_dataset
from walkbench.harness.spec import RunSpec, suite_flags
from walkbench.simulation.errors import ConfigError

FEATURES = [{"name": "f0", "group": "state", "unit": ""}, {"name": "f1", "group": "forces", "unit": "N"}]
MANIFEST = {"features": FEATURES, "labels": [{"name": "slope"}, {"name": "compliance"}], "config": {}, "hash": "x"}


def _frame(n: int, *, newer: bool, seed: int) -> pd.DataFrame:
    """A split of two walks; ``newer`` adds the stance labels and ``label_seen`` (the hip's label
    negated as the stance one, so which column was read is plain)."""
    rng = np.random.default_rng(seed)
    columns = {
        "episode": np.repeat([seed * 2, seed * 2 + 1], [n // 2, n - n // 2]),
        "t": np.tile(np.arange(n // 2 + n % 2), 2)[:n] / 30.0,
        "hip_x": np.linspace(0, 1, n),
        "segment": np.zeros(n, dtype=int),
        "boundary_dist": rng.normal(0, 1, n),
        "fsm_state": np.zeros(n, dtype=int),
        "f0": rng.normal(0, 1, n),
        "f1": rng.normal(0, 1, n),
        "slope": rng.normal(0, 5, n),
        "compliance": rng.normal(5000, 1000, n),
    }
    if newer:
        columns["slope_stance"] = -columns["slope"]
        columns["compliance_stance"] = 10000 - columns["compliance"]
        columns["label_seen"] = np.arange(n) % 4 != 0
    return pd.DataFrame(columns)


def _frames(newer: bool) -> dict[str, pd.DataFrame]:
    return {split: _frame(40, newer=newer, seed=k) for k, split in enumerate(("train", "val", "test"))}


def test_stance_labels_come_from_the_stance_columns_under_the_targets_own_names(tmp_path):
    frames = _frames(newer=True)
    hip = load_dataset(tmp_path, window=3, frames=frames, manifest=MANIFEST).splits
    stance = load_dataset(tmp_path, window=3, frames=frames, manifest=MANIFEST, label_source="stance").splits
    assert stance.test.target_names == hip.test.target_names == ["slope", "compliance"]
    np.testing.assert_allclose(stance.test.targets, -hip.test.targets, atol=1e-5)  # the negated columns
    assert stance.test.target_mean[1] == pytest.approx(10000 - hip.test.target_mean[1])
    assert stance.test.meta["label_seen"].dtype == bool


def test_a_dataset_without_the_stance_columns_runs_on_hip_labels_and_refuses_stance_ones(tmp_path):
    frames = _frames(newer=False)
    hip = load_dataset(tmp_path, window=3, frames=frames, manifest=MANIFEST).splits
    assert "label_seen" not in hip.test.meta
    with pytest.raises(ConfigError, match="no slope_stance, compliance_stance columns .*older walkbench"):
        load_dataset(tmp_path, window=3, frames=frames, manifest=MANIFEST, label_source="stance")


def test_label_is_a_suite_key_with_choices_and_part_of_the_run_cache_key():
    assert "label" in {f.key for f in suite_flags()}
    assert RunSpec(estimator="mean").label_source == "hip"
    with pytest.raises(ConfigError, match="unknown label source 'foot'; known: hip, stance"):
        RunSpec(estimator="mean", label_source="foot").validate()
    assert runner._spec_key(RunSpec(estimator="mean"), "h") != runner._spec_key(
        RunSpec(estimator="mean", label_source="stance"), "h"
    )


def test_the_label_source_is_spelled_label_in_flags_documents_and_suites():
    spec = RunSpec(estimator="mean", label_source="stance")
    document = spec.to_dict()
    assert document["label"] == "stance" and "label_source" not in document  # run and cell keys do not move
    assert RunSpec.from_dict(document) == spec
    assert RunSpec.from_dict({**document, "a_key_from_a_newer_walkbench": 1}) == spec
    (label_flag,) = [f for f in suite_flags() if f.name == "label_source"]
    assert (label_flag.option, label_flag.dest, label_flag.key) == ("--label", "label", "label")


def test_load_splits_label_is_the_deprecated_spelling_of_label_source(tiny_dataset):
    new = walkbench.load_splits(tiny_dataset, window=5, label_source="hip")
    with pytest.warns(DeprecationWarning, match="label_source"):
        old = walkbench.load_splits(tiny_dataset, window=5, label="hip")
    np.testing.assert_array_equal(old.test.y, new.test.y)


def test_observability_splits_the_error_by_whether_the_label_was_seen():
    error = np.array([1.0, -1.0, 3.0, -3.0, 0.5, -0.5, 2.0, 2.0])
    seen = np.array([True, True, False, False, True, True, True, True])
    out = metrics.observability(error, seen, scale=2.0)
    assert out["std_seen"] == pytest.approx(np.std([1.0, -1.0, 0.5, -0.5, 2.0, 2.0]))
    assert out["std_unseen"] == pytest.approx(3.0)
    assert out["std_unseen_phys"] == pytest.approx(6.0)
    assert out["share_unseen"] == pytest.approx(0.25)
    everything_seen = metrics.observability(error, np.ones(8, bool), scale=1.0)
    assert np.isnan(everything_seen["std_unseen"]) and everything_seen["share_unseen"] == 0.0


def test_observability_metrics_are_null_with_the_reason_on_an_older_dataset(tmp_path):
    older = load_dataset(tmp_path, window=3, frames=_frames(newer=False), manifest=MANIFEST).splits.test
    measured = runner._test_metrics(np.zeros_like(older.y, dtype=np.float64), older)
    assert np.isnan(measured["slope"]["std_seen"]) and np.isfinite(measured["slope"]["std"])
    notes = runner.null_notes(measured, observability=runner.unobservable(older, "hip"))
    assert notes["compliance.share_unseen"] == "the dataset has no label_seen column (made by an older walkbench)"
    newer = load_dataset(tmp_path, window=3, frames=_frames(newer=True), manifest=MANIFEST).splits.test
    measured = runner._test_metrics(np.zeros_like(newer.y, dtype=np.float64), newer)
    assert 0 < measured["slope"]["share_unseen"] < 1
    assert not any("share_unseen" in key for key in runner.null_notes(measured))


def test_bench_run_label_stance_on_an_older_dataset_is_refused_before_any_training(
    capsys, monkeypatch, as_format_1, tmp_path
):
    from walkbench.cli import main

    older = as_format_1(tmp_path / "older")
    assert "slope_stance" not in pd.read_parquet(older / "test.parquet").columns
    monkeypatch.setattr(runner, "fit_estimator", lambda *a, **k: pytest.fail("training started"))
    argv = ["run", "--estimator", "mean", "--profile", "quick", "--data", str(older), "--label", "stance"]
    code = main([*argv, "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "--label stance" in err
