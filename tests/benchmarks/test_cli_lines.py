"""Bad input the command line must answer in one line, exit 2, before any work: links as output
folders, names too long for a staging folder, line breaks in values, paths the terminal cannot print."""

import os
import subprocess
import sys

import pytest

from tests.helpers import bench as _run
from tests.helpers import one_line


def _one_line_exit_2(code, out, err, needle):
    assert code == 2, err
    assert needle in err and one_line(err), err
    assert out == ""


@pytest.mark.parametrize("command", ["run", "generate", "suite"])
def test_an_output_folder_that_is_a_link_is_refused_before_any_work(capsys, tmp_path, command):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("the user's")
    link = tmp_path / "out"
    link.symlink_to(mine, target_is_directory=True)
    argv = {
        "run": ("run", "--estimator", "mean", "--profile", "quick", "--out", link),
        "generate": ("data", "generate", "--profile", "quick", "--episodes", 3, "--out", link),
        "suite": ("suite", "regress", "--profile", "quick", "--out", link),
    }[command]
    # generate reads a dataset through a link (reuse), and refuses one that holds anything else.
    _one_line_exit_2(*_run(capsys, *argv), "not a dataset folder" if command == "generate" else "is a link")
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]


def test_a_name_too_long_for_its_staging_folder_is_refused_before_any_work(capsys, tmp_path):
    out = tmp_path / ("r" * 240)  # fits the file system, but ".NAME.partial-XXXXXXXX" would not
    _one_line_exit_2(*_run(capsys, "run", "--estimator", "mean", "--profile", "quick", "--out", out), "too long")


def test_a_line_break_in_a_value_stays_on_one_line(capsys, tmp_path):
    code, out, err = _run(capsys, "eval", tmp_path / "a\nb", "--data", tmp_path)
    _one_line_exit_2(code, out, err, "a\\nb is not a run folder")


def test_a_path_the_terminal_cannot_print_is_escaped_not_a_traceback(tmp_path):
    folder = tmp_path / "r\u00fcn"
    folder.mkdir()
    env = {**os.environ, "PYTHONIOENCODING": "ascii"}
    done = subprocess.run(
        [sys.executable, "-m", "walkbench.cli", "eval", str(folder), "--data", str(folder)],
        capture_output=True,
        env=env,
        timeout=120,
    )
    err = done.stderr.decode("ascii")
    assert done.returncode == 2 and "r\\xfcn is not a run folder" in err and "Traceback" not in err
