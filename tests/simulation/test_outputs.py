"""Output locations: checked before any work, and only folders walkbench wrote are replaced."""

import json
import os

import pytest

from simulation import outputs
from simulation.errors import ConfigError


def test_a_missing_folder_whose_parents_can_be_made_is_accepted_and_nothing_is_created(tmp_path):
    path = tmp_path / "a" / "b" / "c"
    assert outputs.check_location(path) == path
    assert list(tmp_path.iterdir()) == []  # the probe file is gone, no folder was made


@pytest.mark.parametrize(
    "where, needle",
    [
        ("proc", "cannot be written"),
        ("under-a-file", "is a file, not a folder"),
        ("a-file", "is a file, not a folder"),
    ],
)
def test_impossible_locations_are_refused(tmp_path, where, needle):
    (tmp_path / "file").write_text("x")
    path = {
        "proc": "/proc/walkbench-test/out",
        "under-a-file": tmp_path / "file" / "sub" / "out",
        "a-file": tmp_path / "file",
    }[where]
    with pytest.raises(ConfigError, match=needle):
        outputs.check_location(path)
    assert (tmp_path / "file").read_text() == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(ConfigError, match="cannot be written"):
            outputs.check_location(folder / "out")
    finally:
        folder.chmod(0o700)


def test_a_folder_refusing_the_probe_file_is_refused(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(outputs.tempfile, "mkstemp", refuse)
    with pytest.raises(ConfigError, match="cannot be written.*Permission denied"):
        outputs.check_location(tmp_path / "out")


def _run_folder(path, *, marker=True, extra=None, metrics=None):
    path.mkdir(parents=True)
    (path / "metrics.json").write_text(json.dumps(metrics or {"spec": {}, "estimator": {}, "trials": [], "test": {}}))
    (path / "model").mkdir()
    (path / "validation_loss.png").write_bytes(b"png")
    (path / "eval-0123456789ab.json").write_text("{}")
    if marker:
        outputs.write_marker(path, outputs.RUN)
    if extra:
        (path / extra).write_text("the user's")
    return path


def test_missing_empty_and_marked_run_folders_may_be_replaced(tmp_path):
    assert outputs.owned(tmp_path / "missing", outputs.RUN)
    (tmp_path / "empty").mkdir()
    assert outputs.owned(tmp_path / "empty", outputs.RUN)
    assert outputs.owned(_run_folder(tmp_path / "run"), outputs.RUN)
    outputs.claim(tmp_path / "run", outputs.RUN)


@pytest.mark.parametrize("case", ["foreign-file", "no-marker", "other-kind", "garbled-marker", "model-is-a-file"])
def test_folders_walkbench_did_not_write_are_refused(tmp_path, case):
    folder = tmp_path / "run"
    if case == "foreign-file":
        _run_folder(folder, extra="thesis.tex")
    elif case == "no-marker":
        _run_folder(folder, marker=False, metrics={"mine": 1})  # a metrics.json that is not walkbench's
    elif case == "other-kind":
        _run_folder(folder, marker=False)
        outputs.write_marker(folder, outputs.SUITE)
    elif case == "garbled-marker":
        _run_folder(folder)
        (folder / outputs.MARKER).write_text("{not json")
    else:
        folder.mkdir()
        (folder / "model").write_text("a file named like the model folder")
        outputs.write_marker(folder, outputs.RUN)
    before = sorted(p.name for p in folder.iterdir())
    assert not outputs.owned(folder, outputs.RUN)
    with pytest.raises(ConfigError, match="something other than a run folder written by walkbench"):
        outputs.claim(folder, outputs.RUN)
    assert sorted(p.name for p in folder.iterdir()) == before


def test_a_run_folder_holding_bench_walk_folders_is_still_walkbench_s(tmp_path):
    folder = _run_folder(tmp_path / "run")
    walk = folder / "walk-seed0-exact-1"
    walk.mkdir()
    (walk / "estimates.parquet").write_bytes(b"parquet")
    outputs.write_marker(walk, outputs.WALK)
    assert outputs.owned(folder, outputs.RUN)


@pytest.mark.parametrize("case", ["no-marker", "foreign-file", "other-kind"])
def test_a_walk_named_folder_walkbench_did_not_write_keeps_the_run_folder_the_user_s(tmp_path, case):
    folder = _run_folder(tmp_path / "run")
    walk = folder / "walk-my-notes"
    walk.mkdir()
    (walk / ("thesis-draft.txt" if case == "foreign-file" else "walk.gif")).write_text("the user's")
    if case != "no-marker":
        outputs.write_marker(walk, outputs.SUITE if case == "other-kind" else outputs.WALK)
    assert not outputs.owned(folder, outputs.RUN)
    with pytest.raises(ConfigError, match=r"it holds walk-my-notes"):
        outputs.claim(folder, outputs.RUN)
    assert (walk / ("thesis-draft.txt" if case == "foreign-file" else "walk.gif")).read_text() == "the user's"


def test_a_run_folder_from_before_markers_is_recognised_by_its_metrics(tmp_path):
    assert outputs.owned(_run_folder(tmp_path / "run", marker=False), outputs.RUN)


def test_a_suite_folder_from_before_markers_is_recognised_by_its_suite_document(tmp_path):
    folder = tmp_path / "suite"
    (folder / "figures").mkdir(parents=True)
    (folder / "report.md").write_text("# Report")
    (folder / "suite.json").write_text(json.dumps({"suite": "s", "profile": "quick", "cells": [], "dataset_hash": "x"}))
    assert outputs.owned(folder, outputs.SUITE)
    (folder / "suite.json").write_text(json.dumps({"my": "own suite.json"}))
    assert not outputs.owned(folder, outputs.SUITE)


def test_a_suite_interrupted_before_markers_is_recognised_by_its_cells(tmp_path):
    """Cells only (no suite.json yet): resumable if one of its cells is a walkbench cell record."""
    folder = tmp_path / "suite"
    (folder / "cells" / "a1").mkdir(parents=True)
    (folder / "cells" / "b2" / ".run.partial-x").mkdir(parents=True)  # the cell that was running
    (folder / "cells" / "a1" / "cell.json").write_text(json.dumps({"name": "lstm", "spec": {}, "status": "ok"}))
    assert outputs.owned(folder, outputs.SUITE)
    (folder / "cells" / "a1" / "cell.json").write_text(json.dumps({"my": "cell"}))
    assert not outputs.owned(folder, outputs.SUITE)


def test_the_figures_kind_has_no_legacy_form(tmp_path):
    (tmp_path / "features.png").write_bytes(b"someone's picture")
    assert not outputs.owned(tmp_path, outputs.FIGURES)
    outputs.write_marker(tmp_path, outputs.FIGURES)
    assert outputs.owned(tmp_path, outputs.FIGURES)
