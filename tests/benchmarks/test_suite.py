"""Suites: parsing and grids, bad files, cached and resumable runs, the long-form table, the report."""

import json

import pandas as pd
import pytest

from tests.helpers import one_line
from walkbench.cli import main
from walkbench.estimators import registry
from walkbench.harness import suite_runner
from walkbench.harness.suite import load
from walkbench.report.aggregate import CellRow, TargetErrors
from walkbench.report.report import write_report
from walkbench.report.thesis import findings
from walkbench.simulation.errors import ConfigError


def _write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_suites_expand_to_the_thesis_experiments():
    thesis = load("thesis")
    names = [c.name for c in thesis.cells]
    assert names == [
        "shared",
        "separate_slope",
        "separate_compliance",
        "half_width",
        "window[window=15]",
        "window[window=7]",
        "window[window=3]",
        "state_only",
        "forces_only",
        "stance_label",
        "long_segments",
    ]
    assert [c.name for c in thesis.cells if c.dataset] == ["long_segments"]
    assert thesis.datasets["long_segments"].config("paper").sim.terrain.segment_length == 8.0
    assert [s.name for s in thesis.shifts] == ["gentle"] and thesis.shifts[0].slope_max == 3.0
    assert thesis.stretches is not None and (thesis.stretches.length, thesis.stretches.stride) == (2000, 100)
    assert all(c.spec.trials == 3 and c.spec.estimator == "lstm" for c in thesis.cells)
    assert [c.name for c in thesis.cells if c.spec.label_source != "hip"] == ["stance_label"]
    assert {c.spec.window: c.spec.epochs for c in thesis.cells if c.name.startswith("window")} == {15: 20, 7: 20, 3: 20}
    compare = load("compare")
    assert len(compare.cells) == 8 + 8 * 3 + 1
    assert {c.spec.estimator for c in compare.cells} == set(registry.BUILTIN)
    tuned = [c for c in compare.cells if c.spec.params]
    assert [c.name for c in tuned] == ["lstm_tuned"] and tuned[0].spec.estimator == "lstm"
    assert tuned[0].spec.params["optimizer"] == "adamw" and tuned[0].spec.trials == 3
    assert not any(c.spec.params for c in thesis.cells)  # the thesis suite keeps the thesis's protocol


def test_lists_expand_to_grids_and_cells_override(tmp_path):
    path = _write(
        tmp_path,
        'estimator = "mean"\nwindow = [3, 5]\ntrials = 1\nparam.seed = 4\n'
        '[cells.a]\n[cells.b]\nestimator = "svm"\nwindow = 7\nparam.C = [1.0, 2.0]\n',
    )
    cells = load(str(path)).cells
    assert [c.name for c in cells] == ["a[window=3]", "a[window=5]", "b[param.C=1.0]", "b[param.C=2.0]"]
    assert cells[2].spec.estimator == "svm" and cells[2].spec.window == 7
    assert cells[3].spec.params == {"seed": 4, "C": 2.0}


@pytest.mark.parametrize(
    "text, needle",
    [
        ('estimator = "mean"\nwindoww = 3\n', "unknown key 'windoww'"),
        ('estimator = "mean"\nwindow = "big"\n', "window = 'big': expected a whole number"),
        ('estimator = "mean"\nwindow = 0\n', "window must be"),
        ('estimator = "mean"\nwindow = []\n', "empty list"),
        ('estimator = "mean"\n[cells.x]\nfeatures = "smell"\n', "feature group"),
        ("[cells.x]\nwindow = 3\n", "names no estimator"),
        ('estimator = "mean"\nwindow = [3\n', "not valid TOML"),
        ("a = " + "[" * 100_000 + "]" * 100_000 + "\n", "nested too deeply"),
        (
            'estimator = "mean"\n'
            + "".join(
                f"{k} = {list(range(1, 11))}\n"
                for k in ("window", "seed", "epochs", "patience", "trials", "width", "param.a", "param.b")
            ),
            "expands to 100000000 cells",
        ),
    ],
)
def test_bad_suite_files_name_file_key_and_expectation(tmp_path, text, needle):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load(str(path))
    assert needle in str(info.value) and str(path) in str(info.value)


def test_bad_suite_on_the_command_line_is_one_line_and_exit_2(capsys, tmp_path):
    assert main(["suite", "no-such-suite", "--profile", "quick"]) == 2
    err = capsys.readouterr().err
    assert "known: closed-loop, closed-loop-subset, compare, regress, robustness, thesis" in err
    assert len(err.strip().splitlines()) == 1
    path = _write(tmp_path, 'estimator = "mean"\nwidht = 3\n')
    assert main(["suite", str(path), "--profile", "quick", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "widht" in err and str(path) in err and "Traceback" not in err


SMALL = """
window = 5
trials = 2
[cells.mean]
estimator = "mean"
[cells.svm]
estimator = "svm"
[cells.ekf_state]
estimator = "ekf"
features = "state"
[cells.broken]
estimator = "mean"
window = 7
"""


def _fails_at_window_7(real):
    """Mean.fit that raises for the cell at window 7: a cell that fails while it runs."""

    def fit(self, train, val=None):
        if train.window == 7:
            raise RuntimeError("fit failed on purpose")
        return real(self, train, val)

    return fit


@pytest.fixture(scope="module")
def small_suite(tmp_path_factory):
    from walkbench.estimators.mean import Mean

    tmp = tmp_path_factory.mktemp("suite")
    path = _write(tmp, SMALL)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Mean, "fit", _fails_at_window_7(Mean.fit))
        folder = suite_runner.run_suite(str(path), profile="quick", out=tmp / "out", log=lambda *a: None)
    return path, folder


def test_results_are_one_long_table_and_failures_are_recorded(small_suite):
    _, folder = small_suite
    table = pd.read_parquet(folder / "results.parquet")
    for column in (
        "cell",
        "status",
        "estimator",
        "window",
        "features",
        "targets",
        "trial",
        "target",
        "metric",
        "value",
    ):
        assert column in table.columns
    status = dict(table.groupby("cell")["status"].first())
    assert status == {"mean": "ok", "svm": "ok", "ekf_state": "skipped", "broken": "failed"}
    svm_std = table[(table.cell == "svm") & (table.metric == "std")]
    assert sorted(svm_std["target"].unique()) == ["compliance", "slope"] and set(svm_std["trial"]) == {0, 1}
    doc = json.loads((folder / "suite.json").read_text())
    broken = next(c for c in doc["cells"] if c["name"] == "broken")
    assert "fit failed on purpose" in broken["error"]
    skipped = next(c for c in doc["cells"] if c["name"] == "ekf_state")
    assert "skips" in skipped["reason"]


def test_rerun_is_cached_and_force_reruns(small_suite, monkeypatch):
    from walkbench.estimators.mean import Mean

    path, folder = small_suite
    monkeypatch.setattr(Mean, "fit", _fails_at_window_7(Mean.fit))  # the broken cell stays broken
    ran = []
    real = suite_runner.run_cell
    monkeypatch.setattr(suite_runner, "run_cell", lambda *a: ran.append(a[0]) or real(*a))
    suite_runner.run_suite(str(path), profile="quick", out=folder, log=lambda *a: None)
    assert ran == ["broken"]  # only the failed cell is tried again
    ran.clear()
    suite_runner.run_suite(str(path), profile="quick", out=folder, force=True, log=lambda *a: None)
    assert sorted(ran) == ["broken", "ekf_state", "mean", "svm"]


def test_an_interrupted_suite_keeps_its_finished_cells(tmp_path, monkeypatch):
    path = _write(tmp_path, 'window = 5\ntrials = 1\nestimator = "mean"\n[cells.a]\n[cells.b]\nseed = 1\n')
    real = suite_runner.run_cell

    def interrupt_second(name, *rest):
        if name == "b":
            raise KeyboardInterrupt
        return real(name, *rest)

    monkeypatch.setattr(suite_runner, "run_cell", interrupt_second)
    with pytest.raises(KeyboardInterrupt):
        suite_runner.run_suite(str(path), profile="quick", out=tmp_path / "out", log=lambda *a: None)
    ran = []
    monkeypatch.setattr(suite_runner, "run_cell", lambda *a: ran.append(a[0]) or real(*a))
    suite_runner.run_suite(str(path), profile="quick", out=tmp_path / "out", log=lambda *a: None)
    assert ran == ["b"]


def test_cells_run_longest_first_and_results_keep_the_suite_order(tmp_path, monkeypatch):
    path = _write(
        tmp_path,
        'trials = 1\nwindow = 5\n[cells.a]\nestimator = "mean"\n'
        '[cells.b]\nestimator = "lstm"\nepochs = 1\n[cells.c]\nestimator = "svm"\n',
    )
    dispatched = []
    real = suite_runner._execute

    def spy(todo, *args):
        dispatched.extend(name for name, *_ in todo)
        return real(todo, *args)

    monkeypatch.setattr(suite_runner, "_execute", spy)
    folder = suite_runner.run_suite(str(path), profile="quick", out=tmp_path / "out", log=lambda *a: None)
    assert dispatched[0] == "b"
    doc = json.loads((folder / "suite.json").read_text())
    assert [c["name"] for c in doc["cells"]] == ["a", "b", "c"]
    assert list(pd.read_parquet(folder / "results.parquet")["cell"].unique()) == ["a", "b", "c"]


def test_dask_local_cluster_runs_cells(tmp_path):
    path = _write(tmp_path, 'window = 5\ntrials = 1\nestimator = "mean"\n[cells.a]\n[cells.b]\nseed = 1\n')
    folder = suite_runner.run_suite(
        str(path), profile="quick", jobs=2, backend="dask", out=tmp_path / "out", log=lambda *a: None
    )
    doc = json.loads((folder / "suite.json").read_text())
    assert [c["status"] for c in doc["cells"]] == ["ok", "ok"]
    # The cells run on the dask workers give the test metrics that the same cells run here give.
    here = suite_runner.run_suite(str(path), profile="quick", jobs=1, out=tmp_path / "here", log=lambda *a: None)

    def test_metrics(suite_folder):
        rows = pd.read_parquet(suite_folder / "results.parquet")
        return rows[rows["target"].notna()][["cell", "trial", "target", "metric", "value"]].reset_index(drop=True)

    assert len(test_metrics(here)) > 0
    pd.testing.assert_frame_equal(test_metrics(folder), test_metrics(here))


def test_report_is_written_with_embedded_figures(small_suite):
    _, folder = small_suite
    md, html = write_report(folder)
    text = md.read_text()
    assert "| mean |" in text and "failed" in text and "skipped" in text
    assert "## Estimators ranked at window 5" in text and "svm vs mean on slope" in text
    page = html.read_text()
    assert "data:image/png;base64," in page and "<table>" in page
    drawn = sorted(p.name for p in (folder / "figures").iterdir())
    assert "histograms_slope.png" in drawn and "sigma_per_estimator.png" in drawn
    assert "validation_curves.png" not in drawn  # neither the mean label nor the SVM trains in epochs


def _row(cell, window=30, features="all", targets="both", width=128, slope=0.1, compliance=0.1, val=0.05):
    def target(sigma):
        return TargetErrors(mean=0.0, std=sigma, std_ci=(sigma, sigma))

    return CellRow(
        cell=cell,
        status="ok",
        estimator="lstm",
        window=window,
        width=width,
        features=features,
        targets=targets,
        val_min=val,
        val_trials=(val,),
        errors={"slope": target(slope), "compliance": target(compliance)},
    )


def test_findings_are_computed_from_the_numbers():
    rows = [
        _row("shared", slope=0.10, compliance=0.12),
        _row("w15", window=15, slope=0.15, compliance=0.20),
        _row("state_only", features="state", slope=0.12, compliance=0.30),
        _row("forces_only", features="forces", slope=0.20, compliance=0.15),
        _row("half_width", width=64, slope=0.11, compliance=0.13),
    ]
    text = " ".join(findings(rows))
    assert "Longer windows estimate slope better: holds" in text
    assert "State features carry slope better than foot forces: holds" in text
    assert "Half width is worse: holds" in text
    rows[1] = _row("w15", window=15, slope=0.05, compliance=0.20)
    assert "Longer windows estimate slope better: does not hold" in " ".join(findings(rows))


@pytest.mark.parametrize("name", ["../x", "a/b", "a\\\\b", "..", "a..b", "a b", "sü", ""])
def test_a_suite_name_that_is_not_a_plain_folder_name_is_refused(tmp_path, name):
    path = _write(tmp_path, f'name = "{name}"\nestimator = "mean"\n')
    with pytest.raises(ConfigError, match="suite name"):
        load(str(path))


def test_a_suite_file_stem_is_checked_like_a_name(tmp_path):
    with pytest.raises(ConfigError, match="suite name"):
        load(str(_write(tmp_path, 'estimator = "mean"\n', name="two words.toml")))
    assert load(str(_write(tmp_path, 'estimator = "mean"\n', name="fine_name-2.toml"))).name == "fine_name-2"


def test_a_suite_named_to_escape_the_cache_writes_nothing(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("WALKBENCH_CACHE", str(tmp_path / "cache"))
    path = _write(tmp_path, 'name = "../../escaped"\nestimator = "mean"\n')
    assert main(["suite", str(path), "--profile", "quick"]) == 2
    err = capsys.readouterr().err
    assert "suite name" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


@pytest.mark.parametrize("where", ["foreign", "/proc/walkbench-test", "under-a-file"])
def test_suite_out_that_walkbench_cannot_own_fails_before_any_work(capsys, tmp_path, monkeypatch, where):
    monkeypatch.setattr(suite_runner, "profile_dataset", lambda *a, **k: pytest.fail("work started before the check"))
    path = _write(tmp_path, 'estimator = "mean"\n')
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "report.md").write_text("my report")
    (foreign / "suite.json").write_text('{"mine": true}')
    (tmp_path / "file").write_text("x")
    out = {"foreign": foreign, "under-a-file": tmp_path / "file" / "out"}.get(where, where)
    assert main(["suite", str(path), "--profile", "quick", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and one_line(err)
    assert {p.name: p.read_text() for p in foreign.iterdir()} == {
        "report.md": "my report",
        "suite.json": '{"mine": true}',
    }


def test_report_into_a_folder_walkbench_did_not_write_is_refused(capsys, tmp_path):
    (tmp_path / "suite.json").write_text(
        json.dumps({"suite": "s", "profile": "quick", "cells": [], "dataset_hash": "x"})
    )
    (tmp_path / "results.parquet").write_bytes(b"")
    (tmp_path / "report.md").write_text("my notes")
    (tmp_path / "thesis.tex").write_text("mine")
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and ("other than a suite folder" in err or "malformed" in err)
    assert (tmp_path / "report.md").read_text() == "my notes"


def test_a_suite_folder_is_marked_as_walkbench_s(small_suite):
    _, folder = small_suite
    assert json.loads((folder / ".walkbench.json").read_text())["kind"] == "suite"


def test_suite_help_lists_every_shipped_suite(capsys):
    from walkbench.harness.suite import known_suites

    assert main(["suite", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert known_suites() and all(name in text for name in known_suites()) and "robustness" in text


def test_the_readme_s_example_suite_loads(tmp_path):
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = readme.split("A suite file of your own", 1)[1].split("```toml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "my-suite.toml"
    path.write_text(block)
    cells = load(str(path)).cells
    assert [c.name for c in cells] == ["short[window=7]", "short[window=15]", "svm[param.C=1.0]", "svm[param.C=10.0]"]


def test_a_suite_file_may_set_its_profile_and_jobs_and_the_command_line_wins(capsys, tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('profile = "quick"\njobs = 1\nwindow = 5\ntrials = 1\nestimator = "mean"\n[cells.a]\n')
    out = tmp_path / "out"
    assert main(["suite", str(path), "--out", str(out)]) == 0
    assert json.loads((out / "suite.json").read_text())["profile"] == "quick"
    report = (out / "report.md").read_text()
    assert f"`bench suite {path} --profile quick --jobs 1`" in report  # runnable as printed
    capsys.readouterr()
    path.write_text('profile = "huge"\nestimator = "mean"\n')
    assert main(["suite", str(path), "--out", str(out)]) == 2
    assert "profile = 'huge'" in capsys.readouterr().err
