"""`bench run`, `bench eval`, `bench list`: end to end on the quick profile, and every bad input."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import torch

from tests.helpers import bench as _run
from tests.helpers import one_line
from walkbench.estimators import registry


@pytest.fixture(scope="module")
def quick_data():
    from walkbench.simulation.dataset import generate, make_config

    return generate(make_config("quick"), jobs=2)


#: Each built-in estimator twice: small settings on the tiny dataset, and (slow) the quick profile's own
#: settings on its own dataset (networks 128 wide).
CONTRACT_CASES = [
    case
    for name in sorted(registry.BUILTIN)
    for case in (
        pytest.param(name, "small", id=name),
        pytest.param(name, "quick", id=f"{name}-quick-settings", marks=pytest.mark.slow),
    )
]


@pytest.mark.parametrize("name, settings", CONTRACT_CASES)
def test_quick_run_of_every_estimator_writes_the_contract(capsys, request, tmp_path, small_settings, name, settings):
    """The small variant runs on the tiny dataset with small settings; the slow one is the quick profile as is
    (its dataset made from the profile, the one ``quick_data`` made already)."""
    from walkbench.simulation.dataset import load_manifest

    out = tmp_path / name
    if settings == "small":
        data = request.getfixturevalue("tiny_dataset")
        extra = ("--data", data, *small_settings(name))
    else:
        data, extra = request.getfixturevalue("quick_data"), ()
    argv = ("run", "--estimator", name, "--profile", "quick", "--trials", 2, *extra, "--out", out)
    code, stdout, err = _run(capsys, *argv)
    assert code == 0, err
    document = json.loads((out / "metrics.json").read_text())
    for key in ("spec", "n_params", "trials", "test", "n_test", "predict_us_per_window"):
        assert key in document
    assert document["spec"]["dataset_hash"] == load_manifest(data)["hash"]
    assert [t["seed"] for t in document["trials"]] == [0, 1]
    losses = [t["best_val_loss"] for t in document["trials"]]
    assert document["selected_trial"] == losses.index(min(losses))
    for target in ("slope", "compliance"):
        row = document["test"][target]
        for key in ("mean", "std", "rmse", "mae", "std_far", "std_near"):
            assert key in row and f"{key}_phys" in row
        assert row["std"] > 0
        # Every built-in has a predictive sigma: its metrics are numbers, and agree with the file.
        assert all(0 <= row[f"coverage_{p}"] <= 1 for p in (10, 68, 95, 99)) and np.isfinite(row["nll"])
        assert row["coverage_10"] <= row["coverage_68"] <= row["coverage_95"] <= row["coverage_99"]
    predictions = pd.read_parquet(out / "predictions.parquet")
    assert len(predictions) == document["n_test"]
    for target in ("slope", "compliance"):
        inside = (predictions[f"{target}_pred"] - predictions[f"{target}_true"]).abs() <= predictions[f"{target}_sigma"]
        assert inside.mean() == pytest.approx(document["test"][target]["coverage_68"])
        assert (predictions[f"{target}_sigma"] > 0).all()
    assert {p.name for p in out.glob("*.png")} == {
        "validation_loss.png",
        "test_predictions.png",
        "error_histograms.png",
    }
    assert (out / "model" / "estimator.json").is_file()
    assert "selected trial" in stdout
    if name == "mean":
        assert document["n_params"] is None
        # The training mean is 0 in normalised units; the error is then the truth's spread.
        assert predictions["slope_pred"].abs().max() < 1e-4
        assert document["test"]["slope"]["std"] == pytest.approx(predictions["slope_true"].std(ddof=0))
    if registry.load(name).trains_in_epochs:
        width = 8 if settings == "small" else 128
        epochs = 1 if settings == "small" else registry.load(name).quick_params()["epochs"]
        assert document["estimator"]["params"]["width"] == width
        assert [t["epochs"] for t in document["trials"]] == [epochs, epochs]  # patience never stops it sooner
        assert document["n_params"] == _network_parameters(name, width, document["spec"]["window"])
    else:
        assert document["trials"][0]["epochs"] is None
    if name in ("svm", "ekf", "mean", "rocket"):
        assert "width" in document["estimator"]["not_applicable"]


def test_eval_tests_a_saved_model_on_other_walks(capsys, tmp_path, quick_data, small_settings):
    from walkbench.harness.data import load_splits
    from walkbench.simulation.dataset import generate, load_manifest, make_config

    out = tmp_path / "run"
    argv = ("run", "--estimator", "lstm", "--profile", "quick", "--trials", 1, *small_settings("lstm"), "--out", out)
    assert _run(capsys, *argv)[0] == 0
    other = generate(make_config("quick", episodes=3, seconds=6.0, seed=9, slope_max=8.0), tmp_path / "steep")
    code, stdout, err = _run(capsys, "eval", out, "--data", other)
    assert code == 0, err
    other_hash = load_manifest(other)["hash"]
    assert other_hash != json.loads((out / "metrics.json").read_text())["spec"]["dataset_hash"]
    [path] = out.glob("eval-*.json")
    assert path.name == f"eval-{other_hash[:12]}.json"
    result = json.loads(path.read_text())
    assert result["dataset_hash"] == other_hash and result["data"] == str(other)
    # Every window of the other dataset's one test walk (fewer than the 2,000 a run tests on).
    assert result["n_test"] == len(load_splits(other, window=30).test) < 2000
    assert set(result["test"]) == {"slope", "compliance"}
    assert [line.split()[0] for line in stdout.splitlines()] == ["slope", "compliance", str(result["n_test"]), "eval"]


def _network_parameters(name: str, width: int, window: int) -> int:
    """PyTorch's parameter count of the built-in network ``name`` on 45 features and both targets."""
    from walkbench.estimators._torch import RecurrentNet, WindowMLP, count_parameters
    from walkbench.estimators.tcn import TemporalConvNet

    if name in ("mlp", "tcn"):
        return count_parameters((WindowMLP if name == "mlp" else TemporalConvNet)(window, 45, width, 2, 0.2))
    return count_parameters(RecurrentNet(name, 45, width, 2, 0.2))


def test_list_names_every_builtin_without_importing_torch():
    code = (
        "import sys; from walkbench.cli import main; main(['list']); "
        "assert 'torch' not in sys.modules, 'bench list imported torch'"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    for name in registry.BUILTIN:
        assert name in result.stdout
    result = subprocess.run(
        [sys.executable, "-c", "import walkbench.estimators, sys; assert 'torch' not in sys.modules"]
    )
    assert result.returncode == 0


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--estimator", "nope"], "known: lstm"),
        (["--estimator", "lstm", "--window", "0"], "window"),
        (["--estimator", "lstm", "--width", "0"], "width"),
        (["--estimator", "lstm", "--features", "smell"], "feature group"),
        (["--estimator", "lstm", "--targets", "friction"], "targets"),
        (["--estimator", "lstm", "--param", "nonsense=3"], "unknown --param"),
        (["--estimator", "lstm", "--param", "noequals"], "KEY=VALUE"),
        (["--estimator", "ekf", "--features", "state"], "skips"),
        (["--estimator", "lstm", "--profile", "huge"], "profile"),
        (["--estimator", "lstm", "--trials", "0"], "trials"),
        (["--estimator", "lstm", "--trials", "1000000"], "trials must be a whole number in [1, 100]"),
        (["--estimator", "lstm", "--window", "100000"], "window must be a whole number in [1, 10000]"),
        (["--estimator", "lstm", "--width", "1000000"], "width must be"),
        (["--estimator", "lstm", "--epochs", "0"], "epochs"),
        (["--estimator", "lstm", "--threads", "0"], "threads"),
        (["--estimator", "lstm", "--seed", "-1"], "seed must be"),
        (["--estimator", "lstm", "--seed", str(2**32)], "seed must be"),
        (["--estimator", "lstm", "--param", "batch_size=0"], "batch_size=0: must be in [1, 65536]"),
        (["--estimator", "lstm", "--param", "batch_size=2.5"], "batch_size=2.5: expected a whole number"),
        (["--estimator", "lstm", "--param", "lr=fast"], "lr='fast': expected a finite number"),
        (["--estimator", "lstm", "--param", "lr=nan"], "lr='nan'"),
        (["--estimator", "lstm", "--param", "lr=-1e-3"], "lr=-0.001: must be in (0, 10]"),
        (["--estimator", "gru", "--param", "dropout=1.0"], "dropout=1.0: must be in [0, 1)"),
        (["--estimator", "mlp", "--param", "val_windows=True"], "val_windows=True: expected a whole number"),
        (["--estimator", "lstm", "--param", "seed=3"], "--param seed"),
        (["--estimator", "lstm", "--param", "threads=2"], "--param threads"),
        (["--estimator", "svm", "--param", "C=0"], "C=0: must be > 0"),
        (["--estimator", "svm", "--param", "C=[1]"], "C=[1]: expected a finite number"),
        (["--estimator", "svm", "--param", "gamma=fast"], "gamma='fast': must be"),
        (["--estimator", "svm", "--param", "gamma=-2"], "gamma=-2: must be"),
        (["--estimator", "svm", "--param", "representation=pixels"], "representation='pixels'"),
        (["--estimator", "svm", "--param", "max_train=1"], "max_train=1"),
        (["--estimator", "ekf", "--param", "n_models=0"], "n_models=0"),
        (["--estimator", "ekf", "--param", "smooth=inf"], "smooth='inf'"),
        (["--estimator", "ekf", "--param", "fit_windows=ten"], "fit_windows='ten'"),
        (["--estimator", "lstm", "--param", "batches_per_epoch=10**9"], "batches_per_epoch='10**9'"),
        (
            ["--estimator", "lstm", "--param", "batches_per_epoch=1000000000"],
            "batches_per_epoch=1000000000: must be in",
        ),
        (["--estimator", "svm", "--param", "max_train=10000000"], "max_train=10000000: must be in [2, 200000]"),
        (["--estimator", "lstm", "--param", "lr=1e3"], "lr=1000.0: must be in (0, 10]"),
        (["--estimator", "mean", "--window", "1000"], "no window of 1000 samples in the quick profile's walks"),
        (["--estimator", "lstm", "--device", "gpu"], "unknown device 'gpu'; known: auto, cpu, cuda"),
        (["--estimator", "lstm", "--param", "device=cpu"], "--param device: it is a flag of its own"),
        (["--estimator", "lstm", "--param", "optimizer=sgd"], "optimizer='sgd': must be one of rmsprop, adamw"),
        (["--estimator", "lstm", "--param", "schedule=linear"], "schedule='linear': must be one of"),
        (["--estimator", "tcn", "--window", "7"], "its convolutions see 13 samples; window 7 is shorter"),
        (["--estimator", "rocket", "--window", "7"], "MiniRocket's kernels have 9 taps"),
        (["--estimator", "rocket", "--param", "max_train=100000000"], "max_train=100000000: must be in [10, 10000000]"),
    ],
)
def test_bad_run_input_is_one_line_and_exit_2(capsys, argv, needle):
    code, out, err = _run(capsys, "run", "--profile", "quick", *argv)  # a later --profile wins
    assert code == 2, err
    assert needle in err and one_line(err)
    assert out == ""  # nothing else: the one line is all a refused run says


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA GPU")
def test_cuda_without_a_gpu_is_one_line_and_exit_2(capsys):
    code, out, err = _run(capsys, "run", "--estimator", "lstm", "--profile", "quick", "--device", "cuda")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "torch sees no CUDA GPU" in err


@pytest.mark.parametrize("estimator", ["lstm", "gru", "mlp", "tcn"])
def test_bfloat16_on_a_cpu_without_it_is_one_line_and_exit_2(capsys, monkeypatch, estimator):
    from walkbench.estimators import precision

    # An AMD EPYC (AVX2, no bfloat16 products), simulated on any CPU.
    monkeypatch.setattr(precision, "_cpu_flags", lambda: frozenset({"avx2", "fma"}))
    argv = ("run", "--estimator", estimator, "--profile", "quick", "--device", "cpu")
    code, out, err = _run(capsys, *argv, "--param", "precision=bfloat16")
    assert code == 2 and out == "" and one_line(err)
    assert "precision=bfloat16: this CPU has no native bfloat16" in err and "precision=auto" in err


def test_out_that_holds_something_else_is_refused(capsys, tmp_path, quick_data):
    (tmp_path / "precious.txt").write_text("do not delete")
    code, _, err = _run(capsys, "run", "--estimator", "mean", "--profile", "quick", "--out", tmp_path)
    assert code == 2 and "other than a run" in err
    assert (tmp_path / "precious.txt").read_text() == "do not delete"


def test_eval_of_a_folder_that_is_not_a_run(capsys, tmp_path, quick_data):
    code, _, err = _run(capsys, "eval", tmp_path, "--data", quick_data)
    assert code == 2 and "not a run folder" in err


def test_a_run_folder_walkbench_wrote_is_reused_or_replaced_and_an_edited_one_refused(capsys, tmp_path, quick_data):
    out = tmp_path / "run"
    out.mkdir()  # an empty folder is as good as a missing one
    argv = ("run", "--estimator", "mean", "--profile", "quick", "--trials", 1, "--data", quick_data, "--out", out)
    assert _run(capsys, *argv)[0] == 0
    assert json.loads((out / ".walkbench.json").read_text())["kind"] == "run"
    code, stdout, err = _run(capsys, *argv, "--force")
    assert code == 0 and "reused" not in stdout, err  # replaced
    assert not list(tmp_path.glob(".run.*"))  # no staging or old copy left beside it
    (out / "metrics.json").write_text((out / "metrics.json").read_text().replace('"trials"', '"trials" ', 1))
    code, _, err = _run(capsys, *argv, "--force")
    assert code == 2 and "metrics.json, not written by walkbench" in err  # the user's edit is the user's
    assert '"trials" ' in (out / "metrics.json").read_text()


@pytest.mark.parametrize(
    "contents",
    [
        {"metrics.json": '{"spec": {}, "estimator": {}, "trials": [], "test": {}}', "notes.txt": "mine"},
        {"metrics.json": '{"my": "own metrics"}'},
    ],
)
def test_out_with_a_metrics_file_walkbench_did_not_write_is_left_alone(capsys, tmp_path, quick_data, contents):
    for name, text in contents.items():
        (tmp_path / name).write_text(text)
    code, _, err = _run(
        capsys,
        "run",
        "--estimator",
        "mean",
        "--profile",
        "quick",
        "--trials",
        1,
        "--data",
        quick_data,
        "--out",
        tmp_path,
    )
    assert code == 2 and "other than a run folder written by walkbench" in err and len(err.strip().splitlines()) == 1
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == contents


@pytest.mark.parametrize("where", ["/proc/walkbench-test", "under-a-file"])
def test_an_impossible_out_fails_before_any_data_or_training(capsys, tmp_path, monkeypatch, where):
    from walkbench.harness import runner

    monkeypatch.setattr(runner, "open_dataset", lambda *a, **k: pytest.fail("work started before the check"))
    (tmp_path / "file").write_text("x")
    out = where if where.startswith("/") else tmp_path / "file" / "run"
    code, _, err = _run(capsys, "run", "--estimator", "lstm", "--profile", "quick", "--out", out)
    assert code == 2 and "--out" in err and one_line(err)


def test_eval_into_a_run_folder_that_cannot_be_written_fails_first(capsys, tmp_path, monkeypatch, quick_data):
    from walkbench.simulation import outputs

    out = tmp_path / "run"
    assert (
        _run(
            capsys,
            "run",
            "--estimator",
            "mean",
            "--profile",
            "quick",
            "--trials",
            1,
            "--data",
            quick_data,
            "--out",
            out,
        )[0]
        == 0
    )

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(outputs.tempfile, "mkstemp", refuse)
    code, _, err = _run(capsys, "eval", out, "--data", quick_data)
    assert code == 2 and "cannot be written" in err and len(err.strip().splitlines()) == 1
    assert not list(out.glob("eval-*.json"))


def test_training_off_a_terminal_prints_plain_progress_lines(capsys, tmp_path, tiny_dataset):
    code, _, err = _run(
        capsys,
        "run",
        "--estimator",
        "mlp",
        "--profile",
        "quick",
        "--trials",
        "1",
        "--epochs",
        2,
        "--data",
        tiny_dataset,
        "--window",
        5,
        "--out",
        tmp_path / "mlp",
    )
    assert code == 0, err
    assert "mlp epochs 2/2 (100 %)" in err and "val=" in err  # capsys's stderr is not a terminal


def test_a_window_longer_than_every_walk_is_refused_before_training(capsys, tiny_dataset, monkeypatch):
    from walkbench.estimators.mean import Mean

    monkeypatch.setattr(Mean, "fit", lambda *a, **k: pytest.fail("trained"))
    code, _, err = _run(
        capsys, "run", "--estimator", "mean", "--profile", "quick", "--data", tiny_dataset, "--window", 500
    )
    assert code == 2 and "window 500 is longer than the longest walk" in err and "120 samples" in err
    assert len(err.strip().splitlines()) == 1


def test_metrics_json_is_strict_with_null_and_a_reason(capsys, tmp_path, tiny_dataset, monkeypatch):
    from walkbench.harness import metrics

    monkeypatch.setattr(metrics, "NEAR_BOUNDARY_M", -1.0)  # no window is near: std_near has no value
    out = tmp_path / "run"
    code, stdout, err = _run(
        capsys,
        "run",
        "--estimator",
        "mean",
        "--profile",
        "quick",
        "--data",
        tiny_dataset,
        "--window",
        5,
        "--trials",
        1,
        "--out",
        out,
    )
    assert code == 0, err
    text = (out / "metrics.json").read_text()
    document = json.loads(text, parse_constant=lambda c: pytest.fail(f"metrics.json holds {c}"))
    assert document["test"]["slope"]["std_near"] is None
    assert "boundary" in document["notes"]["slope.std_near"]
    assert json.loads((out / "model" / "estimator.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    # A trial's cost: the fit and, apart, the predictions on the test and validation windows.
    (trial,) = document["trials"]
    assert trial["train_seconds"] >= 0 and trial["test_seconds"] >= 0
    assert f"predicting {document['n_test']} test and" in stdout
    # Latencies are timed on one thread, the machine's state kept beside them and printed.
    timed = document["timing"]
    assert timed["threads"] == 1 and timed["cores"] >= 1 and (timed["load_1min"] is None or timed["load_1min"] >= 0)
    assert "us/window (one thread, load " in stdout


@pytest.mark.parametrize(
    "command",
    [
        ["run", "--estimator", "mean", "--profile", "quick"],
        ["data", "generate", "--profile", "quick", "--episodes", "3", "--seconds", "1"],
        ["suite", "regress", "--profile", "quick"],
    ],
)
def test_a_name_too_long_for_the_file_system_is_one_line_and_exit_2(capsys, tmp_path, command):
    code, out, err = _run(capsys, *command, "--out", tmp_path / ("x" * 300))
    assert code == 2 and one_line(err), err
    assert "too long" in err and out == ""


def test_the_python_api_writes_the_figures_a_bench_run_does(tmp_path, tiny_dataset):
    import walkbench

    spec = walkbench.RunSpec(estimator="mean", window=5, trials=1, profile="quick", data=tiny_dataset)
    folder = walkbench.run(spec.replace(out=str(tmp_path / "api")), log=lambda *a: None)
    assert sorted(p.name for p in folder.glob("*.png")) == [
        "error_histograms.png",
        "test_predictions.png",
        "validation_loss.png",
    ]


@pytest.mark.parametrize("load, expected", [(0.0, 2), (1.2, 1), (6.0, 1)])
def test_a_run_takes_the_idle_cores_as_torch_threads_and_says_so(capsys, monkeypatch, tiny_dataset, load, expected):
    import os

    from walkbench.estimators.mlp import MLP
    from walkbench.simulation import vocabulary

    monkeypatch.setattr(vocabulary, "cpu_count", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (load, load, load))
    assert vocabulary.free_cores() == expected
    seen = []
    real = MLP.fit
    monkeypatch.setattr(MLP, "fit", lambda self, *a, **k: seen.append(self.threads) or real(self, *a, **k))
    argv = ("run", "--estimator", "mlp", "--profile", "quick", "--window", 5, "--trials", 1, "--epochs", 1)
    code, out, err = _run(capsys, *argv, "--param", "batches_per_epoch=2", "--data", tiny_dataset, "--force")
    assert code == 0, err
    assert f"{expected} thread(s)" in out.splitlines()[0] and seen == [expected]
