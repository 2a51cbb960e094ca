"""`bench report`: which cached folder a suite name means, and what a quick-profile report leaves out."""

import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from walkbench.cli import main
from walkbench.harness import suite_runner
from walkbench.report import report, tables
from walkbench.report.aggregate import cell_rows
from walkbench.report.report import QUICK_BANNER, write_report
from walkbench.simulation import outputs
from walkbench.simulation.vocabulary import TARGETS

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
    outputs.record(folder, outputs.SUITE, "suite.json")  # as if walkbench had written it so
    try:
        paper = write_report(folder)[0].read_text()
    finally:
        (folder / "suite.json").write_text(json.dumps(doc))
        outputs.record(folder, outputs.SUITE, "suite.json")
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


def test_the_report_is_written_again_when_any_module_of_the_report_package_changes(quick_suite, tmp_path, monkeypatch):
    _, folder, _ = quick_suite
    package = Path(report.__file__).parent
    copy = tmp_path / "report"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(report, "__file__", str(copy / "report.py"))
    before = report.code_digest()
    assert before == report.code_digest()  # read when asked, the same while the code is
    for module in sorted(copy.glob("*.py")):  # every module counts, not a chosen few
        module.write_text(module.read_text() + "\n")
        after = report.code_digest()
        assert after != before, module.name
        before = after
    write_report(folder)
    stamp = (folder / ".report-inputs").read_text()
    (copy / "thesis.py").write_text((copy / "thesis.py").read_text() + "\n")
    write_report(folder)
    assert (folder / ".report-inputs").read_text() != stamp


def test_cell_rows_are_typed_and_a_cell_without_results_prints_its_status():
    rows = []
    for trial, (val, sigma) in enumerate([(0.3, 0.5), (0.2, 0.4)]):
        common = {"cell": "a", "estimator": "gru", "window": 7, "width": 64, "features": "all", "targets": "both"}
        common |= {"trial": trial, "selected": trial == 1, "seed": 5 + trial}
        rows += [{**common, "target": None, "metric": "best_val_loss", "value": val}]
        rows += [{**common, "target": None, "metric": "n_params", "value": 1234.0}]
        rows += [{**common, "target": None, "metric": "train_seconds", "value": 2.0 + trial}]
        rows += [{**common, "target": None, "metric": "test_seconds", "value": 0.5}]
        for target in TARGETS:
            rows += [{**common, "target": target, "metric": "mean", "value": 0.01}]
            rows += [{**common, "target": target, "metric": "std", "value": sigma}]
            rows += [{**common, "target": target, "metric": "std_phys", "value": sigma * 10}]
    suite_doc = {"cells": [{"name": "a", "status": "ok"}, {"name": "b", "status": "failed", "error": "boom"}]}
    a, b = cell_rows(pd.DataFrame(rows), suite_doc)
    assert (a.estimator, a.window, a.width, a.val_trials, a.val_min, a.n_params) == (
        "gru",
        7,
        64,
        (0.3, 0.2),
        0.2,
        1234,
    )
    assert a.train_seconds == pytest.approx(2.5) and a.val_mean == pytest.approx(0.25)
    assert set(a.errors) == set(TARGETS) and a.errors["slope"].std == 0.4 and a.errors["slope"].std_trials == (0.5, 0.4)
    assert np.isnan(a.errors["slope"].std_far)  # not in these results: printed as a dash
    assert not b.ok and b.estimator is None and b.errors == {}
    # The cell's seed is its first trial's, whichever trial's rows come first; not the default: its own entry.
    assert a.seed == cell_rows(pd.DataFrame(rows[::-1]), suite_doc)[0].seed == 5 and a.entry == "a"
    header, body = tables.cells_table([a, b])
    assert len(body[0]) == len(body[1]) == len(header)
    assert body[0][:3] == ["a", "gru", "7"] and body[0][header.index("slope σ (deg)")] == "4.000"
    assert (
        body[0][header.index("compliance σ (stiffness kp, N/m)")] == "4.0"
        and body[0][header.index("params")] == "1,234"
    )
    assert body[1][:3] == ["b", "", ""] and body[1][-1] == "failed: boom" and set(body[1][6:-1]) == {"–"}
    # A trial's cost is its fit and its predictions; a cell run before predictions were timed says
    # that its figure is the fit alone.
    assert body[0][header.index(tables.TRIAL_SECONDS)] == "3.0"
    untimed = replace(a, test_seconds=float("nan"))
    header, body = tables.cells_table([untimed])
    assert tables.TRIAL_SECONDS not in header and body[0][header.index("fit s/trial")] == "2.5"


def test_figures_choose_no_backend_and_never_load_pyplot(tmp_path):
    script = f"""
import sys
import numpy as np, pandas as pd, matplotlib
def refuse(*args, **kwargs):
    raise AssertionError("a library function chose the process's backend")
matplotlib.use = refuse
from walkbench.report import figures
frame = pd.DataFrame({{"slope_true": np.zeros(20), "slope_pred": np.linspace(-1, 1, 20)}})
trial = {{"best_val_loss": 0.5, "history": {{"val_loss": [0.9, 0.5, 0.6]}}}}
doc = {{"spec": {{"estimator": "x"}}, "trials": [trial], "test": {{"slope": {{"mean": 0.0, "std": 0.6}}}}}}
paths = figures.run_figures(__import__("pathlib").Path({str(tmp_path)!r}), doc, frame, ["slope"])
assert all(p.stat().st_size > 0 for p in paths), paths
assert "matplotlib.pyplot" not in sys.modules
"""
    subprocess.run([sys.executable, "-c", script], check=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "error_histograms.png",
        "test_predictions.png",
        "validation_loss.png",
    ]


def test_a_cell_name_with_a_pipe_or_a_line_break_keeps_the_markdown_table_whole():
    from walkbench.report.render import markdown_table

    text = markdown_table((["cell", "σ"], [["a|b", "0.1"], ["two\nlines", "0.2"]]))
    rows = text.splitlines()
    assert len(rows) == 4 and rows[2] == "| a\\|b | 0.1 |" and rows[3] == "| two lines | 0.2 |"


def test_the_produced_by_line_names_a_shipped_suite_by_name_and_a_user_s_by_its_file():
    from walkbench.report.contents import _suite_argument

    assert _suite_argument({"suite": "thesis", "file": "/another/checkout/benchmarks/suites/thesis.toml"}) == "thesis"
    assert _suite_argument({"suite": "mine", "file": "/home/me/mine.toml"}) == "/home/me/mine.toml"
    assert _suite_argument({"suite": "thesis", "file": "/home/me/thesis.toml"}) == "/home/me/thesis.toml"


def test_cell_names_with_dollars_and_braces_are_drawn_as_written(tmp_path, tiny_dataset, monkeypatch):
    """A "$...$" pair in a name is not TeX to matplotlib (it failed to parse), nor are braces a format."""
    from matplotlib.figure import Figure

    from walkbench.report import fig_scales

    names = ["a{b}$x^$", "$\\frac{", "{0}"]
    suite = tmp_path / "odd.toml"
    suite.write_text(
        'trials = 1\nestimator = "mean"\n' + "".join(f"[cells.'{n}']\nwindow = {5 + k}\n" for k, n in enumerate(names))
    )
    monkeypatch.setenv("WALKBENCH_CACHE", str(tmp_path / "cache"))
    folder = suite_runner.run_suite(str(suite), profile="quick", data=str(tiny_dataset), log=lambda *a: None)
    md, _ = write_report(folder)
    assert all(n.replace("|", "\\|") in md.read_text() for n in names)
    assert list((folder / "figures").glob("*.png"))
    fig = Figure()
    axes = fig.add_subplot()
    axes.set_title(names[0])
    fig_scales.save(fig, tmp_path / "title.png")
    assert axes.get_title() == names[0] and not axes.title.get_parse_math()
