"""Datasets walked by a model's gait (``--controller estimated --run RUN``) and a DAgger round's
aggregate: another dataset's walks added to a training split."""

import dataclasses
import json
import shutil

import numpy as np
import pandas as pd
import pytest

from tests.helpers import bench as _run
from tests.helpers import one_line
from walkbench.cli import main
from walkbench.harness.loop_runner import loop_code
from walkbench.harness.model_gait import ModelGait, model_digest
from walkbench.simulation.aggregate import aggregate
from walkbench.simulation.config import SimConfig
from walkbench.simulation.dataset import SPLITS, generate, load_manifest, load_split, make_config, verify
from walkbench.simulation.errors import ConfigError

COMMON = ("--profile", "quick", "--episodes", "3", "--seconds", "3", "--slope-max", "12", "--jobs", "1")


@pytest.fixture(scope="module")
def trained(tiny_mlp_run):
    return tiny_mlp_run


@pytest.fixture(scope="module")
def walked(tmp_path_factory, trained):
    """The same three walks, blind and by the MLP's estimate; and three others by the estimate."""
    tmp = tmp_path_factory.mktemp("walked")
    assert main(["data", "generate", *COMMON, "--out", str(tmp / "blind")]) == 0
    by_model = ("--controller", "estimated", "--run", str(trained))
    assert main(["data", "generate", *COMMON, *by_model, "--out", str(tmp / "model")]) == 0
    assert main(["data", "generate", *COMMON, *by_model, "--seed", "1", "--out", str(tmp / "new_ground")]) == 0
    return tmp / "blind", tmp / "model", tmp / "new_ground"


def test_a_dataset_walked_by_a_model_records_the_model_and_differs_from_the_blind_walks(walked, trained):
    blind, model, _ = walked
    manifest = load_manifest(model)
    assert manifest["config"]["controller"] == "estimated"
    assert manifest["gait"] == {
        "controller": "estimated",
        "estimator": "mlp",
        "mode": "exact",
        "delay_s": 0.0,
        "model": model_digest(trained),
        "code": loop_code(),
    }
    assert "gait" not in load_manifest(blind)
    a, b = load_split(blind, "train"), load_split(model, "train")
    assert a["slope"].tolist()[:30] == b["slope"].tolist()[:30]  # the same ground ...
    assert not np.allclose(a["torso_angle"], b["torso_angle"])  # ... walked by the estimate's gait


def test_the_model_is_part_of_the_dataset_s_key(trained, tmp_path):
    config = make_config("quick", episodes=3, seconds=3.0, slope_max=12.0, controller="estimated")
    gait = ModelGait.of_run(trained, config.sim)
    other = tmp_path / "run"
    shutil.copytree(trained, other)
    weights = sorted(p for p in (other / "model").rglob("*") if p.is_file() and p.name != "estimator.json")[0]
    weights.write_bytes(weights.read_bytes()[:-1] + bytes([weights.read_bytes()[-1] ^ 1]))
    assert model_digest(other) != gait.model
    from walkbench.simulation.dataset import config_key

    changed = dataclasses.replace(gait, run_folder=str(other), model=model_digest(other))
    late = dataclasses.replace(gait, delay=0.3)
    keys = [config_key(config, g) for g in (gait, changed, late, None)]
    assert len(set(keys)) == 4


def test_a_model_changed_after_its_walks_began_stops_them(trained, tmp_path):
    sim = SimConfig()
    gait = ModelGait.of_run(trained, sim)
    stale = dataclasses.replace(gait, model="0" * 64)
    with pytest.raises(ConfigError, match="its model changed since its walks began"):
        stale.open(sim)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--run", "RUN"], "--run and --mode go with --controller estimated, not blind"),
        (["--controller", "oracle", "--mode", "exact"], "--run and --mode go with --controller estimated"),
        (["--controller", "estimated", "--mode", "exact"], "--mode is the streaming mode of --run's model"),
        (["--controller", "estimated", "--run", "RUN", "--jobs", "0"], "jobs must be a positive whole number"),
        (["--controller", "estimated", "--run", "/nonexistent/run"], "is not a run folder"),
        (["--controller", "estimated", "--run", "RUN", "--mode", "stateful"], "unknown mode 'stateful'"),
    ],
)
def test_bad_model_gait_input_is_one_line_and_exit_2(capsys, trained, argv, needle):
    argv = [str(trained) if a == "RUN" else a for a in argv]
    code, _, err = _run(capsys, "data", "generate", *COMMON, "--out", "/nonexistent/never-written", *argv)
    assert code == 2 and needle in err and one_line(err), err


def test_an_aggregate_adds_every_walk_to_the_base_s_training_split_and_keeps_its_val_and_test(walked, tmp_path):
    blind, _, model = walked
    out = aggregate(blind, model, tmp_path / "agg")
    manifest = verify(out)
    base, added = load_manifest(blind), load_manifest(model)
    offset = 1 + max(max(s["episodes"]) for s in base["splits"].values())
    train = load_split(out, "train")
    assert len(train) == len(load_split(blind, "train")) + sum(len(load_split(model, s)) for s in SPLITS)
    assert sorted(train["episode"].unique()) == sorted(
        base["splits"]["train"]["episodes"] + [offset + e for e in range(3)]
    )
    added_walks = train[train["episode"] >= offset]
    every_walk = pd.concat([load_split(model, s) for s in SPLITS]).sort_values(["episode", "t"])
    assert np.array_equal(added_walks["torso_angle"].to_numpy(), every_walk["torso_angle"].to_numpy())
    for split in ("val", "test"):
        pd.testing.assert_frame_equal(load_split(out, split), load_split(blind, split))
    assert manifest["aggregate"]["base"]["hash"] == base["hash"]
    assert manifest["aggregate"]["added"]["gait"] == added["gait"]
    assert manifest["config"] == base["config"] and len(manifest["walks"]) == 6
    from walkbench.simulation.cache import describe

    assert (
        describe(out, "datasets")
        == "dataset, profile custom, 3 walks of 3.0 s, 3 more walks in its train split (an aggregate)"
    )
    assert describe(model, "datasets").endswith(", walked by the estimate of its mlp run")
    assert aggregate(blind, model, out) == out  # reused: the same two datasets
    with pytest.raises(ConfigError, match="already holds a different dataset"):
        aggregate(model, blind, out)


def test_bench_data_aggregate_writes_the_joined_dataset_and_refuses_bad_input_in_one_line(capsys, walked, tmp_path):
    blind, same_ground, model = walked
    code, printed, err = _run(capsys, "data", "aggregate", str(blind), str(model), "--out", str(tmp_path / "joined"))
    assert code == 0, err
    assert printed.splitlines()[0] == f"dataset {tmp_path / 'joined'}"
    train = len(load_manifest(blind)["splits"]["train"]["episodes"]) + 3
    assert f"train {len(load_split(tmp_path / 'joined', 'train'))} samples / {train} walks" in printed
    for argv, needle in [
        ((str(blind), str(same_ground)), "walked on the seed of"),
        ((str(blind), str(tmp_path / "nothing")), "is not a dataset folder"),
    ]:
        code, _, err = _run(capsys, "data", "aggregate", *argv, "--out", str(tmp_path / "never"))
        assert code == 2 and needle in err and one_line(err), err
    assert not (tmp_path / "never").exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("the user's")
    code, _, err = _run(capsys, "data", "aggregate", str(blind), str(model), "--out", str(mine))
    assert code == 2 and one_line(err) and [p.name for p in mine.iterdir()] == ["notes.txt"], err
    assert (mine / "notes.txt").read_text() == "the user's"


def test_datasets_that_cannot_be_joined_are_refused_before_anything_is_written(tiny_dataset, walked, tmp_path):
    blind, same_ground, _ = walked
    out = tmp_path / "never"
    with pytest.raises(ConfigError, match="another simulator config"):
        aggregate(tiny_dataset, same_ground, out)  # ±5° ground, the model's walks ±12°
    with pytest.raises(ConfigError, match="walked on the seed of .* the ground of the base's val and test walks"):
        aggregate(blind, same_ground, out)
    with pytest.raises(ConfigError, match="out must be a path"):
        aggregate(blind, same_ground, 3)
    assert not out.exists()


def test_show_draws_a_model_walked_dataset_s_features_and_says_why_no_walker(capsys, walked, tmp_path):
    _, model, _ = walked
    code, printed, err = _run(capsys, "data", "show", str(model), "--out", str(tmp_path / "fig"), "--gif-seconds", "1")
    assert code == 0, err
    assert [p.name for p in sorted((tmp_path / "fig").glob("*.png"))] == ["features.png"]
    assert "no walker pictures: its walks were walked by a model's estimate" in err
    assert json.loads((model / "manifest.json").read_text())["config"]["controller"] == "estimated"


def test_generate_refuses_a_model_gait_for_a_gait_that_needs_none(trained):
    config = make_config("quick", episodes=3, seconds=3.0)
    with pytest.raises(ConfigError, match="a model walks the estimated gait only"):
        generate(config, gait=ModelGait.of_run(trained, config.sim))
