"""Suites: validated whole before the first cell, failed cells exit 1, cached cells checked before reuse,
damaged suite folders and baselines refused in one line."""

import json

import pandas as pd
import pytest

from tests.helpers import one_line
from walkbench.cli import main
from walkbench.harness import suite_runner
from walkbench.simulation.errors import ConfigError


def _write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _no_cell_may_run(monkeypatch):
    monkeypatch.setattr(suite_runner, "run_cell", lambda *a: pytest.fail("a cell ran"))
    monkeypatch.setattr(suite_runner, "profile_dataset", lambda *a, **k: pytest.fail("a dataset was made"))


@pytest.mark.parametrize(
    "text, needle",
    [
        ('[cells.a]\nestimator = "mean"\n[cells.b]\nestimator = "nope"\n', "cell 'b': unknown estimator 'nope'"),
        (
            '[cells.a]\nestimator = "mean"\n[cells.b]\nestimator = "mean"\nparam.no_such = 1\n',
            "unknown --param no_such",
        ),
        ('estimator = "lstm"\n[cells.a]\nparam.batch_size = [32, 0]\n', "batch_size=0: must be in [1, 65536]"),
        ('estimator = "lstm"\n[cells.a]\nparam.lr = "fast"\n', "lr='fast'"),
        ('estimator = "svm"\n[cells.a]\nparam.C = -1.0\n', "C=-1.0"),
        ('estimator = "mean"\n[cells.a]\nparam.seed = 3\n', "--param seed"),
        ('estimator = "mean"\n[cells.a]\nseed = -1\n', "seed must be"),
        ('estimator = "mean"\n[cells.a]\ntrials = 100000\n', "trials must be"),
        ('estimator = "mean"\n[cells.a]\nwindow = [5, 5000]\n', "cell 'a[window=5000]': no window of 5000 samples"),
    ],
)
def test_a_suite_is_validated_whole_before_its_first_cell(capsys, tmp_path, monkeypatch, text, needle):
    _no_cell_may_run(monkeypatch)
    path = _write(tmp_path, text)
    code = main(["suite", str(path), "--profile", "quick", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and str(path) in err, err
    assert one_line(err)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--address", "tcp://127.0.0.1:9"], "only used with --backend dask"),
        (["--backend", "dask", "--address", "tcp://127.0.0.1:9"], "cannot reach the dask scheduler"),
        (["--jobs", "0"], "jobs"),
        (["--jobs", "100000"], "jobs must be at most"),
        (["--backend", "spark"], "backend"),
        (["--profile", "huge"], "profile"),
    ],
)
def test_bad_suite_flags_are_one_line_and_exit_2(capsys, tmp_path, monkeypatch, argv, needle):
    _no_cell_may_run(monkeypatch)
    path = _write(tmp_path, '[cells.a]\nestimator = "mean"\n')
    code = main(["suite", str(path), "--profile", "quick", "--out", str(tmp_path / "out"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and needle in err, err
    assert one_line(err)


@pytest.fixture()
def done(tmp_path, tiny_dataset):
    """A finished two-cell suite on the tiny dataset."""
    path = _write(tmp_path, 'window = 5\ntrials = 1\nestimator = "mean"\n[cells.a]\n[cells.b]\nseed = 1\n')
    folder = suite_runner.run_suite(
        str(path), profile="quick", out=tmp_path / "out", data=str(tiny_dataset), log=lambda *a: None
    )
    return path, folder, tiny_dataset


def _cell_run(folder, name):
    doc = json.loads((folder / "suite.json").read_text())
    key = next(c["key"] for c in doc["cells"] if c["name"] == name)
    return folder / "cells" / key / "run"


def _delete_predictions(run):
    (run / "predictions.parquet").unlink()


def _truncate_metrics(run):
    text = (run / "metrics.json").read_text()
    (run / "metrics.json").write_text(text[: len(text) // 2])


def _drop_model(run):
    (run / "model" / "estimator.json").unlink()


def _short_predictions(run):
    pd.read_parquet(run / "predictions.parquet").iloc[:3].to_parquet(run / "predictions.parquet", index=False)


def _edit_metrics(run):
    document = json.loads((run / "metrics.json").read_text())
    document["test"]["slope"]["std"] = 0.0
    (run / "metrics.json").write_text(json.dumps(document))


def _garble_cell_record(run):
    (run.parent / "cell.json").write_text("{")


def _wrong_type_in_cell_record(run):
    record = json.loads((run.parent / "cell.json").read_text())
    record["files"] = ["metrics.json"]
    (run.parent / "cell.json").write_text(json.dumps(record))


def _metrics_the_results_table_cannot_read(run):
    """A run document without its estimator entry, in a cell recorded without checksums."""
    document = json.loads((run / "metrics.json").read_text())
    del document["estimator"]
    (run / "metrics.json").write_text(json.dumps(document))
    record = json.loads((run.parent / "cell.json").read_text())
    del record["files"]
    (run.parent / "cell.json").write_text(json.dumps(record))


@pytest.mark.parametrize("damage", [_delete_predictions, _drop_model])
def test_a_cell_missing_files_is_run_again(done, monkeypatch, damage):
    path, folder, data = done
    damage(_cell_run(folder, "b"))
    ran = []
    real = suite_runner.run_cell
    monkeypatch.setattr(suite_runner, "run_cell", lambda *a: ran.append(a[0]) or real(*a))
    suite_runner.run_suite(str(path), profile="quick", out=folder, data=str(data), log=lambda *a: None)
    assert ran == ["b"]
    assert (_cell_run(folder, "b") / "predictions.parquet").is_file()


@pytest.mark.parametrize(
    "damage",
    [
        _truncate_metrics,
        _short_predictions,
        _edit_metrics,
        _garble_cell_record,
        _wrong_type_in_cell_record,
        _metrics_the_results_table_cannot_read,
    ],
)
def test_a_cell_changed_since_walkbench_wrote_it_is_refused_until_moved_away(done, monkeypatch, damage):
    """A file walkbench wrote and somebody changed is no longer walkbench's to overwrite: the suite
    says which, before any work, and runs the cell again once the folder is moved away."""
    import shutil

    path, folder, data = done
    cell = _cell_run(folder, "b").parent
    damage(cell / "run")
    changed = {p: p.read_bytes() for p in cell.rglob("*") if p.is_file()}
    monkeypatch.setattr(suite_runner, "run_cell", lambda *a: pytest.fail("a cell ran"))
    with pytest.raises(ConfigError, match=f"it holds cells/{cell.name}/.*not written by walkbench"):
        suite_runner.run_suite(str(path), profile="quick", out=folder, data=str(data), log=lambda *a: None)
    assert {p: p.read_bytes() for p in cell.rglob("*") if p.is_file()} == changed
    shutil.move(cell, folder.parent / "moved-away")
    monkeypatch.undo()
    suite_runner.run_suite(str(path), profile="quick", out=folder, data=str(data), log=lambda *a: None)
    assert (_cell_run(folder, "b") / "predictions.parquet").is_file()


def test_an_intact_cell_is_reused(done, monkeypatch):
    path, folder, data = done
    monkeypatch.setattr(suite_runner, "run_cell", lambda *a: pytest.fail("an intact cell ran again"))
    suite_runner.run_suite(str(path), profile="quick", out=folder, data=str(data), log=lambda *a: None)


def test_cell_records_and_suite_json_are_strict_json(done):
    _, folder, _ = done
    for path in [folder / "suite.json", *folder.glob("cells/*/cell.json"), *folder.glob("cells/*/run/metrics.json")]:
        json.loads(path.read_text(), parse_constant=lambda c, path=path: pytest.fail(f"{path} holds {c}"))
    record = json.loads(next(folder.glob("cells/*/cell.json")).read_text())
    assert "metrics.json" in record["files"] and "predictions.parquet" in record["files"]


def test_a_suite_with_a_failed_cell_exits_1_and_lists_it(capsys, tmp_path, tiny_dataset, monkeypatch):
    from walkbench import cli
    from walkbench.estimators.mean import Mean

    def fit(self, train, val=None):
        raise RuntimeError("no luck")

    monkeypatch.setattr(Mean, "fit", fit)
    path = _write(tmp_path, 'window = 5\ntrials = 1\n[cells.bad]\nestimator = "mean"\n')
    real = suite_runner.run_suite
    monkeypatch.setattr(suite_runner, "run_suite", lambda *a, **k: real(*a, **{**k, "data": str(tiny_dataset)}))
    code = cli.main(["suite", str(path), "--profile", "quick", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "1 cell(s) failed: bad (EstimatorFailed: mean failed in trial 1: RuntimeError: no luck)" in err


@pytest.mark.parametrize(
    "damage, needle",
    [
        (lambda f: (f / "suite.json").write_text("{"), "suite.json is corrupt"),
        (lambda f: (f / "suite.json").write_text("[]"), "not a suite document"),
        (lambda f: _edit_json(f / "suite.json", lambda d: d.update(wall_seconds="slow")), "wall_seconds must be"),
        (lambda f: _edit_json(f / "suite.json", lambda d: d.update(cells=[{"name": "a"}])), "every cell needs"),
        (lambda f: _edit_json(f / "suite.json", lambda d: d["cells"][0].update(key="../../etc")), "cell key"),
        (lambda f: (f / "results.parquet").write_bytes(b"PAR1 not really"), "results.parquet cannot be read"),
        (lambda f: pd.DataFrame({"x": [1]}).to_parquet(f / "results.parquet"), "no column"),
        (lambda f: _delete_predictions(_cell_run(f, "a")), "cell 'a'"),
    ],
)
def test_a_damaged_suite_folder_is_one_line_exit_2_for_report(capsys, done, damage, needle):
    _, folder, _ = done
    damage(folder)
    code = main(["report", str(folder)])
    err = capsys.readouterr().err
    assert code == 2 and needle in err, err
    assert one_line(err)


def _edit_json(path, change):
    document = json.loads(path.read_text())
    change(document)
    path.write_text(json.dumps(document))


_TOLERANCE = {"k": 4.0, "rel": 1e-4, "abs": 1e-6}


@pytest.mark.parametrize(
    "baseline, needle",
    [
        ({"metrics": {}, "noise": {}, "tolerance": {**_TOLERANCE, "k": "x"}}, "tolerance.k must be a number"),
        ({"metrics": {}, "noise": {}, "tolerance": {**_TOLERANCE, "abs": -1}}, "tolerance.abs must be a number >= 0"),
        ({"metrics": {}, "noise": {}, "tolerance": {**_TOLERANCE, "rel": None}}, "tolerance.rel"),
        ({"metrics": {"lstm": 3}, "noise": {}, "tolerance": _TOLERANCE}, "metrics.lstm must map"),
        ({"metrics": {"lstm": {"slope.std": "low"}}, "noise": {}, "tolerance": _TOLERANCE}, "metrics.lstm must map"),
        (
            {"metrics": {}, "noise": {"lstm": {"slope.std": float("nan")}}, "tolerance": _TOLERANCE},
            "noise.lstm must map",
        ),
        ({"metrics": {}, "noise": {}, "tolerance": _TOLERANCE, "timings_seconds_not_gated": []}, "timings"),
    ],
)
def test_a_baseline_of_the_wrong_types_is_one_line_exit_2(capsys, tmp_path, monkeypatch, baseline, needle):
    monkeypatch.setattr("walkbench.harness.regress.run_in_child", lambda *a, **k: pytest.fail("the suite ran"))
    path = tmp_path / "b.json"
    path.write_text(json.dumps(baseline))
    code = main(["regress", "--baseline", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and needle in err, err
    assert one_line(err)


def test_a_committed_results_folder_says_its_report_needs_the_cells(capsys, tmp_path):
    """results/compare keeps the report and the table, not the runs: one line saying so, not "damaged"."""
    import shutil
    from pathlib import Path

    folder = tmp_path / "compare"
    shutil.copytree(Path(__file__).resolve().parents[2] / "results" / "compare", folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    assert main(["report", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "holds no cells/" in err and one_line(err)
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == before


def test_a_grid_of_thousands_of_cells_is_refused_before_any_cell(capsys, tmp_path):
    path = tmp_path / "huge.toml"
    path.write_text(
        'estimator = "mean"\nwindow = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\nwidth = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n'
        "seed = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]\n"
    )
    assert main(["suite", str(path), "--profile", "quick", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "1100 cells, more than 1000" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_an_empty_hyperparameter_list_is_refused_before_any_work(capsys, tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text('estimator = "mlp"\n[param]\nlr = []\n')
    assert main(["suite", str(path), "--profile", "quick", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"bench: error: {path}: param.lr: an empty list expands to no cell"]
    assert not (tmp_path / "out").exists()
