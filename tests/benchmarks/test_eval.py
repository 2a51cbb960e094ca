"""`bench eval`: a run is checked before its model predicts -- its files, the dataset's features, the windows."""

import dataclasses
import json
import pickle
import shutil

import numpy as np
import pytest

from tests.helpers import bench as _run
from tests.helpers import one_line
from walkbench.cli import main
from walkbench.estimators import registry
from walkbench.simulation.dataset import generate, make_config


@pytest.fixture(scope="module")
def trained(tmp_path_factory, tiny_dataset, tiny_run_flags):
    """An MLP run (weights in an npz) on the tiny dataset."""
    out = tmp_path_factory.mktemp("eval") / "run"
    assert main(["run", "--estimator", "mlp", *tiny_run_flags, "--data", str(tiny_dataset), "--out", str(out)]) == 0
    return out


@pytest.fixture()
def run_copy(trained, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(trained, copy)
    return copy


def _one_line_exit_2(code, err, needle):
    assert code == 2, err
    assert needle in err, err
    assert one_line(err)


def test_weights_are_plain_arrays_and_eval_of_the_same_data_works(capsys, trained, tiny_dataset):
    assert (trained / "model" / "weights.npz").is_file() and not (trained / "model" / "weights.pt").exists()
    with np.load(trained / "model" / "weights.npz", allow_pickle=False) as arrays:
        assert all(arrays[k].dtype != object for k in arrays.files)
    code, stdout, err = _run(capsys, "eval", trained, "--data", tiny_dataset)
    assert code == 0, err
    assert "test windows" in stdout


@pytest.mark.parametrize("name", sorted(registry.BUILTIN))
def test_eval_on_the_run_s_own_data_reproduces_its_test_metrics(
    capsys, tmp_path, tiny_dataset, small_settings, accepted_window, name
):
    """The saved model, loaded again, gives the run's own test metrics on the run's own dataset, bit for bit."""
    run = tmp_path / name
    window = str(accepted_window(name))
    argv = ["run", "--estimator", name, "--profile", "quick", "--window", window, "--trials", "2"]
    assert main([*argv, *small_settings(name), "--data", str(tiny_dataset), "--out", str(run)]) == 0
    document = json.loads((run / "metrics.json").read_text())
    code, stdout, err = _run(capsys, "eval", run, "--data", tiny_dataset)
    assert code == 0, err
    [path] = run.glob("eval-*.json")
    result = json.loads(path.read_text())
    assert path.name == f"eval-{document['spec']['dataset_hash'][:12]}.json"
    assert result["dataset_hash"] == document["spec"]["dataset_hash"]
    assert result["n_test"] == document["n_test"] > 0
    assert result["test"] == document["test"]  # every metric, exactly (JSON floats round-trip)
    assert result["test"] == document["trials"][document["selected_trial"]]["test"]
    assert result["notes"] == document["notes"]
    assert f"{document['n_test']} test windows" in stdout


def test_a_dataset_with_other_features_is_refused_naming_them(capsys, trained, tmp_path):
    config = make_config("quick", episodes=3, seconds=2.0, seed=3)
    sim = dataclasses.replace(config.sim, sensors=dataclasses.replace(config.sim.sensors, force_block=2))
    other = generate(dataclasses.replace(config, sim=sim), tmp_path / "other", jobs=1)
    code, _, err = _run(capsys, "eval", trained, "--data", other)
    _one_line_exit_2(code, err, "does not have the features the model was trained on")
    assert "67 features against the model's 45" in err and "r_foot_force11" in err


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda s: s["feature_schema"][2].update(group="forces"), "has group 'state', the model's had 'forces'"),
        (lambda s: s["feature_schema"][0].update(unit="furlong"), "has unit"),
        (lambda s: (s.pop("feature_schema"), s["features"].reverse()), "another order"),
        (lambda s: (s.pop("feature_schema"), s["features"].pop()), "the model was not trained on l_foot_force10"),
    ],
)
def test_features_that_differ_in_order_group_or_unit_are_refused(capsys, run_copy, tiny_dataset, change, needle):
    path = run_copy / "metrics.json"
    document = json.loads(path.read_text())
    change(document["scaling"])
    if len(document["scaling"]["features"]) != len(document["scaling"]["feature_mean"]):
        document["scaling"]["feature_mean"].pop()
        document["scaling"]["feature_std"].pop()
    path.write_text(json.dumps(document))
    code, _, err = _run(capsys, "eval", run_copy, "--data", tiny_dataset)
    _one_line_exit_2(code, err, needle)


def test_zero_test_windows_is_exit_2_not_nan(capsys, tmp_path, tiny_dataset):
    run = tmp_path / "long"
    argv = [
        "run",
        "--estimator",
        "mean",
        "--profile",
        "quick",
        "--window",
        "60",
        "--trials",
        "1",
        "--data",
        tiny_dataset,
        "--out",
        run,
    ]
    assert _run(capsys, *argv)[0] == 0
    short = generate(make_config("quick", episodes=3, seconds=1.0, seed=2), tmp_path / "short", jobs=1)
    code, _, err = _run(capsys, "eval", run, "--data", short)
    _one_line_exit_2(code, err, "window 60 is longer than the longest walk")


class _RunsCode:
    """A pickle whose loading would run a command (it must never be loaded)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (shutil.copy, (__file__, str(self.marker)))


def _truncate_npz(model, marker):
    data = (model / "weights.npz").read_bytes()
    (model / "weights.npz").write_bytes(data[: len(data) // 2])


def _pickle_in_npz(model, marker):
    np.savez(model / "weights.npz", evil=np.array([_RunsCode(marker)], dtype=object))


def _legacy_pickle(model, marker):
    (model / "weights.npz").unlink()
    (model / "weights.pt").write_bytes(pickle.dumps({"body.1.weight": _RunsCode(marker)}))


def _wrong_shapes(model, marker):
    np.savez(model / "weights.npz", **{"body.1.weight": np.zeros((2, 2), np.float32)})


def _garbled_json(model, marker):
    (model / "estimator.json").write_text("{not json")


def _bad_param(model, marker):
    doc = json.loads((model / "estimator.json").read_text())
    doc["params"]["width"] = "wide"
    (model / "estimator.json").write_text(json.dumps(doc))


def _bad_shape_state(model, marker):
    doc = json.loads((model / "estimator.json").read_text())
    doc["state"]["shape"] = "big"
    (model / "estimator.json").write_text(json.dumps(doc))


def _nan_weights(model, marker):
    with np.load(model / "weights.npz") as arrays:
        weights = {k: arrays[k] for k in arrays.files}
    weights = {k: np.full_like(v, np.nan) for k, v in weights.items()}
    np.savez(model / "weights.npz", **weights)


def _no_model(model, marker):
    shutil.rmtree(model)


@pytest.mark.parametrize(
    "tamper, needle",
    [
        (_truncate_npz, "cannot be loaded"),
        (_pickle_in_npz, "cannot be loaded"),
        (_legacy_pickle, "cannot be loaded"),
        (_wrong_shapes, "cannot be loaded"),
        (_garbled_json, "cannot be loaded"),
        (_bad_param, "width='wide'"),
        (_bad_shape_state, "state.shape"),
        (_nan_weights, "non-finite"),
        (_no_model, "no saved model"),
    ],
)
def test_a_tampered_model_is_one_line_exit_2_and_runs_no_code(capsys, run_copy, tiny_dataset, tmp_path, tamper, needle):
    marker = tmp_path / "code-ran"
    tamper(run_copy / "model", marker)
    code, _, err = _run(capsys, "eval", run_copy, "--data", tiny_dataset)
    _one_line_exit_2(code, err, needle)
    assert not marker.exists()


def test_an_older_run_with_torch_weights_still_loads(capsys, run_copy, tiny_dataset):
    import torch

    with np.load(run_copy / "model" / "weights.npz") as arrays:
        state = {k: torch.from_numpy(arrays[k]) for k in arrays.files}
    torch.save(state, run_copy / "model" / "weights.pt")
    (run_copy / "model" / "weights.npz").unlink()
    code, _, err = _run(capsys, "eval", run_copy, "--data", tiny_dataset)
    assert code == 0, err


@pytest.mark.parametrize(
    "content, needle",
    [
        ("{truncated", "is corrupt"),
        ("[]", "is malformed"),
        ("[" * 100_000 + "]" * 100_000, "is corrupt (RecursionError)"),
        ('{"spec": {}, "scaling": {}, "estimator": {}}', "is malformed"),
    ],
)
def test_a_damaged_metrics_json_is_one_line_exit_2(capsys, run_copy, tiny_dataset, content, needle):
    (run_copy / "metrics.json").write_text(content)
    code, _, err = _run(capsys, "eval", run_copy, "--data", tiny_dataset)
    _one_line_exit_2(code, err, needle)


def test_eval_writes_strict_json(capsys, trained, tiny_dataset):
    assert _run(capsys, "eval", trained, "--data", tiny_dataset)[0] == 0
    for path in trained.glob("eval-*.json"):
        json.loads(path.read_text(), parse_constant=lambda c, path=path: pytest.fail(f"{path} holds {c}"))


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), 1e300, "abc"])
def test_implausible_scaling_statistics_are_refused(capsys, run_copy, tiny_dataset, value):
    path = run_copy / "metrics.json"
    document = json.loads(path.read_text())
    document["scaling"]["feature_std"][0] = value
    path.write_text(json.dumps(document))
    code, _, err = _run(capsys, "eval", run_copy, "--data", tiny_dataset)
    _one_line_exit_2(code, err, "scaling.feature_std")


@pytest.mark.parametrize("kind", ["link", "folder"])
def test_eval_never_writes_through_a_link_or_over_a_folder(capsys, run_copy, tiny_dataset, tmp_path, kind):
    from walkbench.simulation.dataset import load_manifest

    target = run_copy / f"eval-{load_manifest(tiny_dataset)['hash'][:12]}.json"
    for old in run_copy.glob("eval-*.json"):
        old.unlink()
    mine = tmp_path / "mine.txt"
    mine.write_text("mine")
    target.symlink_to(mine) if kind == "link" else target.mkdir()
    code, _, err = _run(capsys, "eval", run_copy, "--data", tiny_dataset)
    _one_line_exit_2(code, err, "not a result walkbench wrote")
    assert mine.read_text() == "mine" and (target.is_symlink() if kind == "link" else target.is_dir())


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda d: d["spec"].update(window=True), "is malformed"),
        (lambda d: d["spec"].update(window=d["spec"]["window"] + 2), "estimator.json says the model takes windows of"),
        (lambda d: d["spec"].update(targets="slope"), "spec.targets 'slope' names other targets"),
        (lambda d: d["spec"].update(targets="speed"), "spec.targets 'speed' names other targets"),
        (lambda d: d["scaling"].update(targets=["compliance", "slope"]), "names other targets than scaling.targets"),
    ],
)
@pytest.mark.parametrize("command", ["eval", "stream"])
def test_a_metrics_json_that_contradicts_the_model_is_refused(capsys, run_copy, tiny_dataset, edit, needle, command):
    """The saved model's own record of its input wins over an edited ``metrics.json``: refused, one line."""
    path = run_copy / "metrics.json"
    document = json.loads(path.read_text())
    edit(document)
    path.write_text(json.dumps(document))
    code, _, err = _run(capsys, command, run_copy, "--data", tiny_dataset)
    _one_line_exit_2(code, err, needle)
