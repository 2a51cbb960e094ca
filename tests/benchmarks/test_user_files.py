"""Nothing of the user's is deleted or overwritten: each way a command could once touch a user's file.

Ownership is by the marker's record of what walkbench wrote (names and sha256), never by a name
walkbench writes: a user's file named like walkbench's is the user's, and so is a file walkbench
wrote that the user changed since.
"""

import json
import shutil
from pathlib import Path

import pytest

from tests.helpers import bench as _run
from walkbench.cli import main
from walkbench.harness import runner
from walkbench.harness.spec import RunSpec
from walkbench.simulation import cache, outputs


@pytest.fixture(scope="module")
def mean_run(tmp_path_factory, tiny_dataset):
    """A finished `mean` run on the tiny dataset (seconds), and the flags that made it."""
    out = tmp_path_factory.mktemp("user-files") / "run"
    argv = ("run", "--estimator", "mean", "--profile", "quick", "--window", 5, "--trials", 1)
    argv += ("--data", tiny_dataset, "--out", out)
    assert main([str(a) for a in argv]) == 0
    return out, argv


@pytest.fixture()
def run_folder(mean_run, tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(mean_run[0], folder)  # byte for byte what walkbench wrote, marker and all
    argv = tuple(folder if a == mean_run[0] else a for a in mean_run[1])
    return folder, argv


def _walk_folder(run: Path, name: str = "walk-seed0-exact-1") -> Path:
    """A folder as `bench walk` leaves it in a run folder."""
    walk = run / name
    walk.mkdir()
    (walk / "estimates.parquet").write_bytes(b"estimates")
    (walk / "walk.gif").write_bytes(b"GIF89a")
    outputs.write_marker(walk, outputs.WALK)
    return walk


@pytest.mark.parametrize(
    "name", ["my_plot.png", "eval-my-notes.json", "model/my-notes.txt", "walk-seed0-exact-1/walk.mp4", "metrics.json"]
)
def test_a_run_over_a_folder_holding_a_user_s_file_is_refused_and_the_file_kept(capsys, run_folder, name):
    folder, argv = run_folder
    if name.startswith("walk-"):
        _walk_folder(folder)
    path = folder / name
    path.write_text("the user's")  # metrics.json: walkbench's, but changed by the user since
    code, out, err = _run(capsys, *argv, "--force")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert name in err and "not written by walkbench" in err
    assert path.read_text() == "the user's"


def test_a_rerun_reuses_the_finished_run_and_keeps_the_walk_folders(capsys, run_folder):
    folder, argv = run_folder
    walk = _walk_folder(folder)
    before = (folder / "metrics.json").read_bytes()
    code, out, err = _run(capsys, *argv)
    assert code == 0, err
    assert "reused (--force trains again)" in out
    assert (folder / "metrics.json").read_bytes() == before
    code, out, err = _run(capsys, *argv, "--force")
    assert code == 0, err
    assert "reused" not in out
    assert json.loads((folder / "metrics.json").read_text())["trials"]  # a new run
    assert (walk / "walk.gif").read_bytes() == b"GIF89a" and outputs.owned(walk, outputs.WALK)
    assert outputs.owned(folder, outputs.RUN)
    assert not list(folder.parent.glob(".run.*")) and not list(folder.parent.glob("run.kept-*"))


def test_a_file_the_user_adds_while_the_run_publishes_is_kept(run_folder, tiny_dataset):
    """Checked at the start, the folder may change while the run trains: a file put there meanwhile
    moves into the new run folder (a name walkbench writes too: kept beside it, and said)."""
    folder, _ = run_folder

    def user_adds_files(staging, *args):
        (folder / "added-while-training.txt").write_text("the user's")
        (folder / "predictions.parquet").write_text("the user's own predictions")  # over walkbench's

    spec = RunSpec(estimator="mean", profile="quick", window=5, trials=1, data=str(tiny_dataset), out=str(folder))
    runner.run(spec, log=lambda *a: None, figures=user_adds_files, force=True)
    assert (folder / "added-while-training.txt").read_text() == "the user's"
    kept = folder.parent / "run.kept-1"
    assert (kept / "predictions.parquet").read_text() == "the user's own predictions"
    assert (folder / "predictions.parquet").read_bytes()[:4] == b"PAR1"  # the new run's


def test_eval_never_writes_over_a_user_s_file(capsys, run_folder, tiny_dataset):
    folder, _ = run_folder
    code, out, _ = _run(capsys, "eval", folder, "--data", tiny_dataset)
    assert code == 0 and "eval result" in out
    written = next(folder.glob("eval-*.json"))
    written.write_text("the user's notes")  # the user's now
    code, out, err = _run(capsys, "eval", folder, "--data", tiny_dataset)
    assert code == 2 and "not a result walkbench wrote" in err
    assert written.read_text() == "the user's notes"


def test_suite_force_never_deletes_a_user_s_file_in_a_cell(capsys, tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text('window = 5\ntrials = 1\nestimator = "mean"\n[cells.a]\n')
    out = tmp_path / "suite"
    assert _run(capsys, "suite", path, "--profile", "quick", "--out", out)[0] == 0
    cell = next((out / "cells").iterdir())
    (cell / "my-notes.txt").write_text("the user's")
    code, _, err = _run(capsys, "suite", path, "--profile", "quick", "--out", out, "--force")
    assert code == 2 and "my-notes.txt" in err and len(err.strip().splitlines()) == 1
    assert (cell / "my-notes.txt").read_text() == "the user's"


def test_report_never_writes_through_a_link_in_figures(capsys, tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text('window = 5\ntrials = 1\nestimator = "mean"\n[cells.a]\n')
    out = tmp_path / "suite"
    assert _run(capsys, "suite", path, "--profile", "quick", "--out", out)[0] == 0
    figure = next((out / "figures").glob("*.png"))
    mine = tmp_path / "mine.png"
    mine.write_bytes(b"the user's picture")
    figure.unlink()
    figure.symlink_to(mine)
    (out / ".report-inputs").unlink()  # the report would be redrawn
    for argv in (("report", out), ("suite", path, "--profile", "quick", "--out", out)):
        code, _, err = _run(capsys, *argv)
        assert code == 2 and figure.name in err, err
        assert mine.read_bytes() == b"the user's picture"


@pytest.mark.parametrize("case", ["manifest", "copied-marker", "walk-files", "changed-dataset-file"])
def test_cache_clear_leaves_user_folders_that_look_like_walkbench_s(capsys, tmp_path, monkeypatch, case):
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path / "cache"))
    kind = {"manifest": "datasets", "copied-marker": "runs", "walk-files": "walks"}.get(case, "datasets")
    folder = tmp_path / "cache" / kind / "mine"
    folder.mkdir(parents=True)
    if case == "manifest":
        (folder / "manifest.json").write_text('{"my": "manifest"}')
    elif case == "copied-marker":
        (folder / "notes.txt").write_text("the user's")
        real = tmp_path / "real-run"
        real.mkdir()
        (real / "metrics.json").write_text("{}")
        outputs.write_marker(real, outputs.RUN)
        shutil.copy(real / outputs.MARKER, folder / outputs.MARKER)
    elif case == "walk-files":
        (folder / "walk-00001.npz").write_text("the user's")
    else:
        (folder / "train.parquet").write_text("walkbench's")
        outputs.write_marker(folder, outputs.DATASET)
        (folder / "train.parquet").write_text("changed by the user")
    theirs = tmp_path / "cache" / "runs" / "walkbench-s"
    theirs.mkdir(parents=True)
    (theirs / "metrics.json").write_text("{}")
    outputs.write_marker(theirs, outputs.RUN)
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    code, out, _ = _run(capsys, "cache", "clear")
    assert code == 0 and str(folder) in out
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before
    assert not theirs.exists()  # walkbench's own folder is removed
