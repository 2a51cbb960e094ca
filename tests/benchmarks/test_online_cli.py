"""A saved run online: ``load_streamer`` in physical units, ``bench stream`` and ``bench walk``."""

import json
import re
import shutil

import numpy as np
import pandas as pd
import pytest

from tests.helpers import bench as _run
from tests.helpers import one_line
from walkbench import load_streamer
from walkbench.cli import main
from walkbench.simulation.errors import ConfigError


def _one_line_exit_2(code, err, needle):
    assert code == 2, err
    assert needle in err, err
    assert one_line(err)


@pytest.fixture(scope="module")
def trained(tiny_mlp_run):
    return tiny_mlp_run


@pytest.fixture(scope="module")
def slope_only(tmp_path_factory, tiny_dataset):
    """A run of the training-mean estimator (it has a sigma) for the slope alone."""
    out = tmp_path_factory.mktemp("online") / "mean"
    argv = ["run", "--estimator", "mean", "--profile", "quick", "--window", "5", "--targets", "slope"]
    assert main([*argv, "--data", str(tiny_dataset), "--out", str(out)]) == 0
    return out


@pytest.fixture()
def run_copy(trained, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(trained, copy)
    return copy


def _test_walks(tiny_dataset):
    from walkbench.simulation.dataset import load_manifest, load_split

    names = [f["name"] for f in load_manifest(tiny_dataset)["features"]]
    frame = load_split(tiny_dataset, "test")
    return frame, names


def _replay(streamer, frame, names):
    """Every test sample's physical estimate ``(n, targets)``, each walk from a reset."""
    estimates = []
    for _, walk in frame.groupby("episode", sort=False):
        streamer.reset()
        estimates += [streamer.update(row).mean for row in walk[names].to_numpy()]
    return np.array(estimates)


def test_physical_estimates_are_the_run_s_normalised_predictions_scaled_back(trained, tiny_dataset):
    frame, names = _test_walks(tiny_dataset)
    streamer = load_streamer(trained)
    estimates = _replay(streamer, frame, names)
    assert streamer.targets == ("slope", "compliance") and streamer.units == ("deg", "N/m")
    predictions = pd.read_parquet(trained / "predictions.parquet")
    # predictions.parquet: the run's normalised predictions at its test windows, scaled back there.
    row_of = {(e, t): k for k, (e, t) in enumerate(zip(frame["episode"], frame["t"]))}
    rows = [row_of[(e, t)] for e, t in zip(predictions["episode"], predictions["t"])]
    for j, target in enumerate(streamer.targets):
        np.testing.assert_allclose(estimates[rows, j], predictions[f"{target}_pred_phys"], rtol=1e-5, atol=1e-4)
    window = json.loads((trained / "metrics.json").read_text())["spec"]["window"]
    assert np.isnan(estimates[: window - 1]).all() and np.isfinite(estimates[window - 1 :]).all()


def test_a_raw_sample_of_another_length_is_refused(trained):
    streamer = load_streamer(trained)
    with pytest.raises(ValueError, match=r"\(45,\) features in the dataset's order"):
        streamer.update(np.zeros(44))


def test_an_unknown_mode_names_the_estimator_s_modes(trained):
    with pytest.raises(ConfigError, match="unknown mode 'stateful' for estimator mlp; its modes: exact"):
        load_streamer(trained, "stateful")


def test_a_run_without_a_model_or_with_a_damaged_metrics_json_is_a_config_error(trained, run_copy):
    (run_copy / "metrics.json").write_text("[]")
    with pytest.raises(ConfigError, match="is malformed"):
        load_streamer(run_copy)
    (run_copy / "metrics.json").write_text((trained / "metrics.json").read_text())
    shutil.rmtree(run_copy / "model")
    with pytest.raises(ConfigError, match="no saved model"):
        load_streamer(run_copy)


def test_a_model_saved_without_its_input_shape_gets_it_from_the_run(trained, run_copy, tiny_dataset):
    path = run_copy / "model" / "estimator.json"
    document = json.loads(path.read_text())
    assert document.pop("input")
    path.write_text(json.dumps(document))
    frame, names = _test_walks(tiny_dataset)
    np.testing.assert_array_equal(
        _replay(load_streamer(run_copy), frame, names), _replay(load_streamer(trained), frame, names)
    )


def test_stream_prints_latency_and_the_error_sigma_of_every_finite_estimate(capsys, trained, tiny_dataset):
    from walkbench.estimators import registry
    from walkbench.harness.data import load_dataset
    from walkbench.harness.run_folder import load_model

    code, out, err = _run(capsys, "stream", trained, "--data", tiny_dataset)
    assert code == 0, err
    assert "mode exact: latency p50" in out and "us an update (" in out
    assert re.search(r"untimed; one thread, load (\d+\.\d\d|unknown) on \d+ core\(s\)\)", out)  # how it was timed
    # The same sigma from the batch path: every test window predicted at once, errors in physical units.
    document = json.loads((trained / "metrics.json").read_text())
    spec, scaling = document["spec"], document["scaling"]
    test = load_dataset(tiny_dataset, window=spec["window"], stats=scaling).splits.test
    prediction = load_model(registry.load("mlp"), trained / "model").predict(test.X)
    for j, target in enumerate(scaling["targets"]):
        error = (prediction[:, j] - test.y[:, j]) * scaling["target_std"][j]
        line = next(line for line in out.splitlines() if line.strip().startswith(target))
        assert f"{error.std() / scaling['target_std'][j]:.4f} normalised" in line, line
        assert f"{error.std():.3f}" in line and f"over {len(test)} samples" in line, line
    # Without --data: the dataset the run was tested on, the same figures.
    code, again, err = _run(capsys, "stream", trained)
    assert code == 0 and f"on the test walks of {tiny_dataset}" in again, err
    assert [line for line in again.splitlines() if "normalised" in line] == [
        line for line in out.splitlines() if "normalised" in line
    ]


def _tampered_dataset(tiny_dataset, tmp_path):
    copy = tmp_path / "data"
    shutil.copytree(tiny_dataset, copy)
    with open(copy / "test.parquet", "ab") as handle:
        handle.write(b"\0")
    return copy


@pytest.mark.parametrize(
    "case",
    ["no model", "other features", "unknown mode", "tampered dataset", "model shape", "huge window", "bad label"],
)
def test_stream_refuses_bad_input_in_one_line(capsys, run_copy, tiny_dataset, tmp_path, case):
    data, extra = tiny_dataset, []
    if case in ("model shape", "huge window"):
        path = run_copy / "model" / "estimator.json"
        document = json.loads(path.read_text())
        if case == "model shape":
            document["input"]["n_features"] -= 1
        else:
            document["input"]["window"] = 10**9  # would need hundreds of GB of ring buffer
        path.write_text(json.dumps(document))
        needle = "damaged"  # the model file against its own state, or against metrics.json
    elif case == "bad label":
        path = run_copy / "metrics.json"
        document = json.loads(path.read_text())
        document["spec"]["label"] = "bogus"
        path.write_text(json.dumps(document))
        needle = "spec.label must be one of hip, stance"
    elif case == "no model":
        shutil.rmtree(run_copy / "model")
        needle = "no saved model"
    elif case == "other features":
        path = run_copy / "metrics.json"
        document = json.loads(path.read_text())
        document["scaling"].pop("feature_schema", None)
        document["scaling"]["features"].reverse()
        path.write_text(json.dumps(document))
        needle = "does not have the features the model was trained on"
    elif case == "unknown mode":
        extra, needle = ["--mode", "fast"], "unknown mode 'fast'"
    else:
        data, needle = _tampered_dataset(tiny_dataset, tmp_path), "test.parquet"
    code, out, err = _run(capsys, "stream", run_copy, "--data", data, *extra)
    _one_line_exit_2(code, err, needle)
    assert out == ""


def test_walk_writes_estimates_and_a_gif(capsys, trained, tmp_path):
    from PIL import Image

    out = tmp_path / "walk"
    code, printed, err = _run(capsys, "walk", trained, "--seconds", "3", "--seed", "4", "--out", out)
    assert code == 0, err
    assert "real-time factor" in printed and "% of the loop" in printed
    table = pd.read_parquet(out / "estimates.parquet")
    assert list(table.columns) == [
        "t", "hip_x", "slope", "compliance", "slope_est", "compliance_est", "slope_sigma", "compliance_sigma",
        "controller", "sensor_flags",
    ]  # fmt: skip
    assert set(table["controller"]) == {"blind"} and set(table["sensor_flags"]) == {""}  # healthy sensors
    summary = json.loads((out / "walk.json").read_text())
    assert summary["controller"] == "blind" and summary["ground"]["seed"] == 4 and summary["fell"] is False
    assert summary["distance_m"] == pytest.approx(summary["speed_mps"] * 3.0)
    assert len(table) == 90 and np.allclose(np.diff(table["t"]), 1 / 30, atol=1e-3)
    window = json.loads((trained / "metrics.json").read_text())["spec"]["window"]
    assert table["slope_est"].isna().sum() == window - 1 and table["compliance"].between(1000, 3000).all()
    # The sigma is there wherever the estimate is, and positive.
    assert (table["slope_sigma"].isna() == table["slope_est"].isna()).all() and (
        table["slope_sigma"].dropna() > 0
    ).all()
    with Image.open(out / "walk.gif") as gif:
        assert gif.n_frames == 30  # 3 s at 10 frames a second
    assert (out / "walk.gif").stat().st_size < 3e6


def test_walk_of_a_single_target_with_a_sigma_writes_only_its_columns(capsys, slope_only, tmp_path):
    out = tmp_path / "walk"
    code, _, err = _run(capsys, "walk", slope_only, "--seconds", "1", "--out", out)
    assert code == 0, err
    table = pd.read_parquet(out / "estimates.parquet")
    assert list(table.columns) == ["t", "hip_x", "slope", "slope_est", "slope_sigma", "controller", "sensor_flags"]
    assert (table["slope_sigma"].dropna() > 0).all() and table["slope_sigma"].notna().sum() == len(table) - 4


def test_the_estimator_in_the_loop_only_reads_the_walk(trained, tmp_path):
    from walkbench.harness.walk import NEW_WALK, WalkSpec, walk
    from walkbench.simulation.config import DatasetConfig, from_dict
    from walkbench.simulation.dataset import load_manifest
    from walkbench.simulation.terrain import walk_terrain
    from walkbench.simulation.walking import simulate

    result = walk(trained, WalkSpec(seconds=2.0, seed=3, out=str(tmp_path / "walk")))
    dataset = json.loads((trained / "metrics.json").read_text())["spec"]["dataset"]
    sim = from_dict(DatasetConfig, load_manifest(dataset)["config"]).sim
    alone = simulate(sim, walk_terrain(sim.terrain, 2.0, 3, NEW_WALK), 2.0)
    np.testing.assert_array_equal(result.walk.features, alone.features)
    assert len(result.frames) == len(result.estimates) == len(alone.t) == 60


def test_the_default_walk_folder_is_a_new_one_in_the_run_folder(capsys, run_copy):
    from walkbench.simulation import outputs

    first = run_copy / "walk-seed0-exact-1"
    first.mkdir()
    outputs.write_marker(first, outputs.WALK)  # as an earlier bench walk left it
    code, printed, err = _run(capsys, "walk", run_copy, "--seconds", "0.5")
    assert code == 0, err
    assert str(run_copy / "walk-seed0-exact-2" / "walk.gif") in printed
    assert [p.name for p in first.iterdir()] == [outputs.MARKER]
    # A run folder holding walks is still walkbench's own: a rerun may replace it, the cache clear it.
    assert outputs.owned(run_copy, outputs.RUN)


@pytest.mark.parametrize(
    "flags, needle",
    [
        (["--seconds", "0"], "seconds must be positive"),
        (["--seconds", "5000"], "seconds must be between"),
        (["--seconds", "301"], "seconds must be at most 300 for bench walk"),
        (["--stiffness", "3000", "1000"], "stiffness must be LO HI"),
        (["--slope-max", "50"], "slope-max must be in [0, 45)"),
        (["--mode", "stateful"], "unknown mode 'stateful'"),
        (["--out", "FOREIGN"], "holds something other than a walk folder"),
        (["--no-model"], "no saved model"),
        (["--controller", "smart"], "unknown controller 'smart'; known: blind, oracle, estimated"),
        (["--controller", "oracle", "--delay", "-1"], "delay must be in [0, 10] s"),
        (["--controller", "estimated", "--delay", "nan"], "delay must be in [0, 10] s"),
        (["--controller", "estimated", "--foreign-feature"], "the raw samples lack 1 feature(s)"),
    ],
)
def test_walk_refuses_bad_input_in_one_line_before_walking(capsys, run_copy, tmp_path, flags, needle):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("the user's")
    if flags == ["--no-model"]:
        shutil.rmtree(run_copy / "model")
        flags = []
    if "--foreign-feature" in flags:  # a run trained on a feature this simulator does not measure
        document = json.loads((run_copy / "metrics.json").read_text())
        document["scaling"]["features"][0] = "ankle_torque"
        (run_copy / "metrics.json").write_text(json.dumps(document))
        flags = flags[:-1]
    flags = [str(foreign) if f == "FOREIGN" else f for f in flags]
    code, out, err = _run(capsys, "walk", run_copy, *flags)
    _one_line_exit_2(code, err, needle)
    assert out == ""
    assert (foreign / "notes.txt").read_text() == "the user's" and len(list(foreign.iterdir())) == 1
    assert not list(run_copy.glob("walk-*"))


def test_an_estimated_controller_walks_by_the_estimate_of_each_sample(capsys, trained, tmp_path):
    from walkbench.simulation.config import AdaptationConfig

    out = tmp_path / "walk"
    code, printed, err = _run(capsys, "walk", trained, "--controller", "estimated", "--seconds", "3", "--out", out)
    assert code == 0, err
    assert "controller estimated" in printed
    table = pd.read_parquet(out / "estimates.parquet")
    assert set(table["controller"]) == {"estimated"}
    limits = AdaptationConfig()
    for target, (lo, hi) in (("slope", (-limits.slope_limit, limits.slope_limit)), ("compliance", limits.kp_range)):
        estimate, belief = table[f"{target}_est"], table[f"{target}_belief"]
        assert belief[estimate.isna()].isna().all()  # no estimate yet (the window fills): still blind
        np.testing.assert_array_equal(belief[estimate.notna()], estimate[estimate.notna()].clip(lo, hi))
    assert json.loads((out / "walk.json").read_text())["controller"] == "estimated"
    blind = pd.read_parquet(_walk_blind(capsys, trained, tmp_path) / "estimates.parquet")
    assert not np.array_equal(blind["hip_x"], table["hip_x"])  # the belief moved the walker


def test_the_closed_loop_walks_a_run_s_estimate_and_times_its_updates(trained):
    from walkbench.harness.closed_loop import Ground, LoopPlan, Walker, walk_ground

    walker = Walker("estimated", run_folder=str(trained), estimator="mlp", training="blind_gait")
    rows = walk_ground(Ground("flat", 5.0), walker, LoopPlan(walks=2, seconds=3.0, seed=9), jobs=2)
    assert [r["walk"] for r in rows] == [0, 1]
    for row in rows:
        assert (row["controller"], row["estimator"], row["training"]) == ("estimated", "mlp", "blind_gait")
        assert 0 < row["update_p50_us"] <= row["update_p99_us"] < 33_000  # inside a sample's 33 ms
        assert row["belief_sigma_slope"] >= 0 and row["belief_sigma_kp"] >= 0


def _walk_blind(capsys, trained, tmp_path):
    out = tmp_path / "blind"
    code, _, err = _run(capsys, "walk", trained, "--seconds", "3", "--out", out)
    assert code == 0, err
    return out


def test_a_walk_with_no_run_walks_blind_or_by_the_truth_into_the_current_folder(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    code, printed, err = _run(capsys, "walk", "--controller", "oracle", "--seconds", "2", "--delay", "0.1")
    assert code == 0, err
    out = tmp_path / "walk-seed0-oracle-1"
    table = pd.read_parquet(out / "estimates.parquet")
    assert list(table.columns) == [
        "t",
        "hip_x",
        "slope",
        "compliance",
        "slope_belief",
        "compliance_belief",
        "controller",
    ]
    lag = 3  # 0.1 s at 30 Hz: the truth of sample k is the belief from sample k + 3 on
    np.testing.assert_array_equal(table["slope_belief"][lag:], table["slope"][:-lag])
    assert table["slope_belief"][:lag].isna().all()
    summary = json.loads((out / "walk.json").read_text())
    assert (summary["controller"], summary["delay_s"], summary["estimator"]) == ("oracle", 0.1, None)
    assert summary["ground"]["slope_max"] == 5.0  # the paper profile's ground
    code, printed, err = _run(capsys, "walk", "--seconds", "1")
    assert code == 0, err
    assert (tmp_path / "walk-seed0-blind-1" / "walk.gif").is_file()
    assert list(pd.read_parquet(tmp_path / "walk-seed0-blind-1" / "estimates.parquet").columns) == [
        "t", "hip_x", "slope", "compliance", "controller"
    ]  # fmt: skip


@pytest.mark.parametrize(
    "flags, needle",
    [
        (["--controller", "estimated"], "--controller estimated needs a run folder"),
        (["--mode", "stateful"], "--mode stateful streams a run's estimator: give the run folder"),
        (["--controller", "oracle", "--seconds", "0"], "seconds must be positive"),
    ],
)
def test_a_walk_with_no_run_refuses_what_needs_one_in_one_line(capsys, monkeypatch, tmp_path, flags, needle):
    monkeypatch.chdir(tmp_path)
    code, out, err = _run(capsys, "walk", *flags)
    _one_line_exit_2(code, err, needle)
    assert out == "" and not list(tmp_path.iterdir())


def test_stream_splits_the_error_sigma_by_time_into_the_walk(monkeypatch, trained, tiny_dataset):
    from walkbench.estimators import registry
    from walkbench.harness import online_model
    from walkbench.harness.data import load_dataset
    from walkbench.harness.run_folder import load_model

    monkeypatch.setattr(online_model, "ELAPSED_BLOCK_S", 2.0)  # the tiny walks last 4 s: two blocks
    _, results = online_model.replay_test(trained, tiny_dataset, "exact")
    document = json.loads((trained / "metrics.json").read_text())
    spec, scaling = document["spec"], document["scaling"]
    test = load_dataset(tiny_dataset, window=spec["window"], stats=scaling).splits.test
    error = load_model(registry.load("mlp"), trained / "model").predict(test.X) - test.y
    block = np.minimum(test.meta["t"][test.ends] // 2.0, 1)  # the last sample, at 4 s, joins [2, 4)
    for j, target_error in enumerate(results[0].errors):
        expected = [error[block == b, j].std() for b in (0, 1)]
        np.testing.assert_allclose(target_error.std_by_elapsed, expected, rtol=1e-4)


@pytest.mark.parametrize("edit", ["slope_max", "dt"])
def test_walk_refuses_a_run_whose_dataset_manifest_was_edited(capsys, run_copy, tiny_dataset, tmp_path, edit):
    """The walk's ground comes from the run's dataset manifest: checked first, never used edited."""
    data = tmp_path / "data"
    shutil.copytree(tiny_dataset, data)
    manifest = json.loads((data / "manifest.json").read_text())
    if edit == "slope_max":
        manifest["config"]["sim"]["terrain"]["slope_max"] = 30.0
    else:
        manifest["config"]["sim"]["body"]["dt"] = 0
    (data / "manifest.json").write_text(json.dumps(manifest))
    document = json.loads((run_copy / "metrics.json").read_text())
    document["spec"]["dataset"] = str(data)
    (run_copy / "metrics.json").write_text(json.dumps(document))
    code, out, err = _run(capsys, "walk", run_copy, "--seconds", "2")
    _one_line_exit_2(code, err, "fails its check")
    assert not list(run_copy.glob("walk-*"))


def test_a_dead_force_sensor_in_a_streamed_walk_is_flagged_within_a_window(trained, tiny_dataset):
    frame, names = _test_walks(tiny_dataset)
    walk = frame[frame["episode"] == frame["episode"].iloc[0]][names].to_numpy().copy()
    from walkbench.harness.sensor_health import MIN_SAMPLES

    window = json.loads((trained / "metrics.json").read_text())["spec"]["window"]
    streamer = load_streamer(trained)
    healthy = [streamer.update(row).flags for row in walk]
    assert not any(healthy)  # the walk as it was: its feet lift, but no group reads dead for a window
    dies = 20
    walk[dies:, [k for k, n in enumerate(names) if n.startswith("r_foot_force")]] = 0.0  # 0 N from sample 20
    streamer.reset()
    flags = [streamer.update(row).flags for row in walk]
    first = next(k for k, f in enumerate(flags) if f)
    # At most that many samples after it died; sooner when the foot was in the air (0 N) just before.
    assert dies <= first <= dies + max(window, MIN_SAMPLES) - 1 and flags[first] == ("r_foot forces",)
