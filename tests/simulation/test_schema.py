"""The feature schema and what a dataset holds (section 4.3.1)."""

import numpy as np
import pandas as pd
import pytest

from walkbench.simulation.dataset import load_manifest, load_split, make_config
from walkbench.simulation.sensors import LABELS, feature_schema, force_features


def test_schema_has_23_state_and_22_force_features():
    schema = feature_schema()
    groups = [f["group"] for f in schema]
    assert len(schema) == 45
    assert groups.count("state") == 23 and groups.count("forces") == 22
    assert groups[:23] == ["state"] * 23
    assert len({f["name"] for f in schema}) == 45
    assert all(f["unit"] for f in schema)


def test_force_features_average_over_steps_then_in_blocks_of_four():
    per_vertex = np.arange(2 * 22 * 2, dtype=float).reshape(2, 22, 2)  # fx0, fz0, fx1, fz1, ...
    out = force_features(per_vertex * 3, n_steps=3, block=4)
    assert out.shape == (22,)
    assert out[0] == np.mean([0, 1, 2, 3])
    assert out[11] == np.mean([44, 45, 46, 47])  # the left foot starts after the right's 11


def test_dataset_columns_labels_and_ranges(tiny_dataset):
    manifest = load_manifest(tiny_dataset)
    assert [f["name"] for f in manifest["features"]] == [f["name"] for f in feature_schema()]
    assert [label["name"] for label in manifest["labels"]] == [label["name"] for label in LABELS]
    frames = [load_split(tiny_dataset, s) for s in ("train", "val", "test")]
    data = pd.concat(frames)
    assert {"episode", "t", "hip_x", "segment", "boundary_dist", "fsm_state"} <= set(data.columns)
    assert data["slope"].abs().max() <= 5.0
    assert data["compliance"].between(1000.0, 3000.0).all()
    assert set(data["fsm_state"].unique()) <= {1, 2, 3, 4}
    assert data["boundary_dist"].abs().max() <= 2.0 + 1e-9
    # 30 Hz sampling
    t = frames[0].loc[frames[0]["episode"] == frames[0]["episode"].iloc[0], "t"].to_numpy()
    assert np.allclose(np.diff(t), 1 / 30, atol=0.0006)
    # The ground carries the walker's weight: a force feature is the mean of 4 components (two vertices'
    # fx and fz), so 4 x the sum of a sample's 22 is the total ground force, fx + fz. Over a walk the
    # vertical part averages m g (90 kg, ~883 N) and the horizontal part little (the speed barely changes).
    body = make_config("quick").sim.body
    weight = (body.torso_mass + 2 * (body.upper_leg_mass + body.lower_leg_mass + body.foot_mass)) * body.gravity
    assert weight == pytest.approx(882.9)
    forces = data[[f"{foot}_foot_force{k}" for foot in ("r", "l") for k in range(11)]]
    total = 4.0 * forces.sum(axis=1)
    per_walk = total.groupby(data["episode"]).mean()
    assert len(per_walk) == 3
    assert ((per_walk > 0.95 * weight) & (per_walk < 1.05 * weight)).all(), per_walk.to_dict()
    assert total.max() > 1.5 * weight  # heel strikes: the landing foot's impact exceeds the weight
    assert np.isfinite(data.select_dtypes("number").to_numpy()).all()
