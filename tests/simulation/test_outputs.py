"""Output locations: checked before any work, and only folders walkbench wrote are replaced."""

import json
import os

import pytest

from walkbench.simulation import outputs
from walkbench.simulation.errors import ConfigError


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


@pytest.mark.parametrize(
    "case",
    ["foreign-file", "no-marker", "other-kind", "garbled-marker", "edited-file", "copied-marker", "link", "old-marker"],
)
def test_folders_walkbench_did_not_write_are_refused(tmp_path, case):
    folder = tmp_path / "run"
    if case == "foreign-file":
        _run_folder(folder, extra="my_plot.png")  # named like walkbench's figures: a name decides nothing
    elif case == "no-marker":
        _run_folder(folder, marker=False)
    elif case == "other-kind":
        _run_folder(folder, marker=False)
        outputs.write_marker(folder, outputs.SUITE)
    elif case == "garbled-marker":
        _run_folder(folder)
        (folder / outputs.MARKER).write_text("{not json")
    elif case == "edited-file":
        _run_folder(folder)
        (folder / "metrics.json").write_text('{"my": "notes"}')  # recorded, but not this content
    elif case == "copied-marker":
        _run_folder(tmp_path / "a-run")
        folder.mkdir()
        (folder / "metrics.json").write_text('{"my": "metrics"}')
        (folder / outputs.MARKER).write_bytes((tmp_path / "a-run" / outputs.MARKER).read_bytes())
    elif case == "link":
        _run_folder(folder)
        (tmp_path / "mine.txt").write_text("the user's")
        (folder / "model" / "weights.npz").symlink_to(tmp_path / "mine.txt")
    else:
        _run_folder(folder, marker=False)
        (folder / outputs.MARKER).write_text(json.dumps({"kind": "run", "written_by": "walkbench"}))  # format 1
    users = {  # the files that are the user's in each case, with their content
        "foreign-file": ["my_plot.png"],
        "edited-file": ["metrics.json"],
        "copied-marker": ["metrics.json"],
        "link": ["model/weights.npz"],
        "other-kind": [],  # walkbench's, as a suite: not a run to replace, but nothing of the user's
    }.get(
        case, [p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() and p.name != outputs.MARKER]
    )
    contents = {name: (folder / name).read_bytes() for name in users}
    assert not outputs.owned(folder, outputs.RUN)
    with pytest.raises(ConfigError, match="something other than a run folder written by walkbench"):
        outputs.claim(folder, outputs.RUN)
    left = outputs.remove(folder)  # what is not walkbench's is left, and named
    assert set(contents) <= set(left)
    assert {name: (folder / name).read_bytes() for name in users} == contents
    assert (tmp_path / "mine.txt").read_text() == "the user's" if case == "link" else True


def test_remove_deletes_exactly_the_recorded_files_and_keeps_the_rest(tmp_path):
    folder = _run_folder(tmp_path / "run")
    (folder / "my_plot.png").write_text("the user's")
    (folder / "model" / "notes.txt").write_text("the user's too")
    (folder / "metrics.json").write_text('{"edited": true}')  # recorded, then changed: the user's now
    left = outputs.remove(folder)
    assert sorted(left) == ["metrics.json", "model/notes.txt", "my_plot.png"]
    assert (folder / "my_plot.png").read_text() == "the user's"
    assert (folder / "model" / "notes.txt").read_text() == "the user's too"
    assert (folder / "metrics.json").read_text() == '{"edited": true}'
    assert not (folder / "validation_loss.png").exists() and not (folder / "eval-0123456789ab.json").exists()


def test_remove_never_follows_a_link(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "data.csv").write_text("precious")
    folder = _run_folder(tmp_path / "run")
    (folder / "model" / "linked").symlink_to(outside, target_is_directory=True)
    assert outputs.remove(folder) == ["model/linked"]
    assert (outside / "data.csv").read_text() == "precious"


def test_may_write_only_a_missing_or_unchanged_recorded_file(tmp_path):
    folder = _run_folder(tmp_path / "run")
    assert outputs.may_write(folder, "eval-new.json")
    assert outputs.may_write(folder, "metrics.json")
    (folder / "metrics.json").write_text("{}")
    assert not outputs.may_write(folder, "metrics.json")
    (tmp_path / "mine").write_text("x")
    (folder / "eval-link.json").symlink_to(tmp_path / "mine")
    assert not outputs.may_write(folder, "eval-link.json")
    assert not outputs.may_write(tmp_path, "anything")  # no record: nothing may be written


def test_a_run_folder_holding_bench_walk_folders_is_still_walkbench_s(tmp_path):
    folder = _run_folder(tmp_path / "run")
    walk = folder / "walk-seed0-exact-1"
    walk.mkdir()
    (walk / "estimates.parquet").write_bytes(b"parquet")
    outputs.write_marker(walk, outputs.WALK)
    assert outputs.owned(folder, outputs.RUN)


@pytest.mark.parametrize("case", ["no-marker", "added-after", "edited"])
def test_a_walk_named_folder_walkbench_did_not_write_keeps_the_run_folder_the_user_s(tmp_path, case):
    folder = _run_folder(tmp_path / "run")
    walk = folder / "walk-my-notes"
    walk.mkdir()
    (walk / "walk.gif").write_text("walkbench's" if case != "no-marker" else "the user's")
    if case != "no-marker":
        outputs.write_marker(walk, outputs.WALK)
    name = "thesis-draft.txt" if case == "added-after" else "walk.gif"
    (walk / name).write_text("the user's")
    assert not outputs.owned(folder, outputs.RUN)
    with pytest.raises(ConfigError, match=f"it holds walk-my-notes/{name}"):
        outputs.claim(folder, outputs.RUN)
    assert (walk / name).read_text() == "the user's"


def test_folders_from_before_records_are_not_taken_for_walkbench_s(tmp_path):
    """A run or suite folder an older walkbench wrote (no record of its files) is refused, not guessed at."""
    assert not outputs.owned(_run_folder(tmp_path / "run", marker=False), outputs.RUN)
    folder = tmp_path / "suite"
    (folder / "figures").mkdir(parents=True)
    (folder / "suite.json").write_text(json.dumps({"suite": "s", "profile": "quick", "cells": [], "dataset_hash": "x"}))
    assert not outputs.owned(folder, outputs.SUITE)
    with pytest.raises(ConfigError, match="no record of what walkbench wrote"):
        outputs.claim(folder, outputs.SUITE)


def test_a_staging_folder_is_walkbench_s_and_a_dead_writer_s_is_cleaned(tmp_path):
    folder = tmp_path / "suite"
    cell = folder / "cells" / "a1"
    cell.mkdir(parents=True)
    staging = cell / ".run.partial-x"
    staging.mkdir()
    outputs.mark_partial(staging)
    (staging / "metrics.json").write_text("{}")  # a run killed while it was written
    outputs.write_marker(folder, outputs.SUITE)
    assert outputs.owned(folder, outputs.SUITE)
    marker = json.loads((staging / outputs.MARKER).read_text())
    (staging / outputs.MARKER).write_text(json.dumps({**marker, "pid": 2**22 + 1}))  # no such process
    assert outputs.clean_partials(cell / "run") == [staging] and not staging.exists()


def test_the_figures_kind_has_no_legacy_form(tmp_path):
    (tmp_path / "features.png").write_bytes(b"someone's picture")
    assert not outputs.owned(tmp_path, outputs.FIGURES)
    outputs.write_marker(tmp_path, outputs.FIGURES)
    assert outputs.owned(tmp_path, outputs.FIGURES)
