"""`bench report`: which cached folder a suite name means, and what a quick-profile report leaves out."""

import json

import pytest

from benchmarks.cli import main
from benchmarks.harness import suite_runner
from benchmarks.report.report import QUICK_BANNER, write_report

# Cells named as the thesis's experiments, run by the cheapest estimator: the report would set them
# beside the thesis's figures if it were not the quick profile.
THESIS_LIKE = """
trials = 1
window = 5
[cells.shared]
estimator = "mean"
[cells.separate_slope]
estimator = "mean"
targets = "slope"
[cells.separate_compliance]
estimator = "mean"
targets = "compliance"
"""


@pytest.fixture(scope="module")
def quick_suite(tmp_path_factory, tiny_dataset):
    """The thesis-like suite on the quick profile (on the tests' tiny dataset), in its default folder
    of a private cache."""
    tmp = tmp_path_factory.mktemp("report")
    path = tmp / "thesislike.toml"
    path.write_text(THESIS_LIKE)
    cache = tmp / "cache"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("WALKBENCH_CACHE", str(cache))
        folder = suite_runner.run_suite(str(path), profile="quick", data=str(tiny_dataset), log=lambda *a: None)
    return path, folder, cache


def test_a_quick_report_says_it_is_a_smoke_test_and_leaves_the_thesis_out(quick_suite):
    _, folder, _ = quick_suite
    md, html = write_report(folder)
    text = md.read_text()
    assert text.splitlines()[2] == f"> **{QUICK_BANNER}**" and QUICK_BANNER in html.read_text()
    assert "Table 5.1 on our data" in text and "thesis trials" not in text
    assert "Beside the thesis's published figures" not in text and "The thesis's conclusions" not in text
    # The same results labelled as the paper profile are compared with the thesis.
    doc = json.loads((folder / "suite.json").read_text())
    (folder / "suite.json").write_text(json.dumps({**doc, "profile": "paper"}))
    try:
        paper = write_report(folder)[0].read_text()
    finally:
        (folder / "suite.json").write_text(json.dumps(doc))
    assert QUICK_BANNER not in paper
    assert "Beside the thesis's published figures" in paper and "thesis trials" in paper


def test_report_by_name_finds_the_one_profile_that_was_run(quick_suite, capsys, monkeypatch):
    path, folder, cache = quick_suite
    monkeypatch.setenv("WALKBENCH_CACHE", str(cache))
    assert main(["report", str(path)]) == 0
    assert str(folder / "report.md") in capsys.readouterr().out


@pytest.mark.parametrize(
    "folders, argv, needle",
    [
        ([], [], "suite thesislike has no results in"),
        (["quick"], ["--profile", "paper"], "has no paper results in"),
        (["quick", "paper"], [], "has results for the profiles quick, paper; choose one with --profile"),
        (["quick"], ["--profile", "huge"], "unknown profile 'huge'"),
    ],
)
def test_report_by_name_without_a_single_match_is_one_line_and_exit_2(
    tmp_path, capsys, monkeypatch, folders, argv, needle
):
    path = tmp_path / "thesislike.toml"
    path.write_text(THESIS_LIKE)
    monkeypatch.setenv("WALKBENCH_CACHE", str(tmp_path / "cache"))
    for profile in folders:
        (tmp_path / "cache" / "suites" / f"thesislike-{profile}").mkdir(parents=True)
    assert main(["report", str(path), *argv]) == 2
    [line] = capsys.readouterr().err.strip().splitlines()
    assert needle in line
