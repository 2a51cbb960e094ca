"""The feature schema and what a dataset holds (section 4.3.1)."""

import numpy as np
import pandas as pd

from simulation.dataset import load_manifest, load_split
from simulation.sensors import LABELS, feature_schema, force_features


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
    # Foot forces respond to contact: the stance foot carries roughly body weight (~883 N).
    vertical = data[[f"r_foot_force{k}" for k in range(11)] + [f"l_foot_force{k}" for k in range(11)]]
    assert vertical.to_numpy().max() > 10.0
    assert np.isfinite(data.select_dtypes("number").to_numpy()).all()
