"""Dataset format 2 (stance labels, label_seen) and the format-1 folders made before it."""

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from walkbench.simulation import integrity
from walkbench.simulation.dataset import (
    FORMAT,
    SPLITS,
    has_observability,
    label_sources,
    load_manifest,
    load_split,
    verify,
)
from walkbench.simulation.errors import DatasetError
from walkbench.simulation.vocabulary import LABEL_SOURCES, META_COLUMNS, label_columns

NEW_COLUMNS = ("slope_stance", "compliance_stance", "label_seen")


def test_a_new_dataset_is_format_2_with_stance_labels_and_label_seen(tiny_dataset):
    manifest = load_manifest(tiny_dataset)
    assert manifest["format"] == FORMAT == 2
    assert manifest["label_columns"] == {source: label_columns(source) for source in LABEL_SOURCES}
    assert manifest["meta"] == list(META_COLUMNS) and "label_seen" in manifest["meta"]
    assert has_observability(manifest) and label_sources(manifest) == ("hip", "stance")
    data = pd.concat([load_split(tiny_dataset, split) for split in SPLITS])
    assert data["label_seen"].dtype == bool
    assert 0.5 < data["label_seen"].mean() <= 1.0
    assert data["slope_stance"].abs().max() <= 5.0
    assert data["compliance_stance"].between(1000.0, 3000.0).all()
    # Where the stance foot's segment is the hip's (most samples on 4 m segments) the labels agree.
    agree = (data["slope_stance"] == data["slope"]) & (data["compliance_stance"] == data["compliance"])
    assert agree.mean() > 0.5


@pytest.mark.parametrize("keep_checksums", [True, False], ids=["checksums", "full-check"])
def test_a_format_1_folder_still_verifies_and_loads(as_format_1, tiny_dataset, tmp_path, keep_checksums):
    old = as_format_1(tmp_path / "old", keep_checksums)
    manifest = verify(old)
    assert manifest["format"] == 1
    assert not has_observability(manifest) and label_sources(manifest) == ("hip",)
    frame = load_split(old, "train")
    assert not set(NEW_COLUMNS) & set(frame.columns)
    assert np.array_equal(frame["slope"], load_split(tiny_dataset, "train")["slope"])


def test_the_full_check_wants_the_columns_the_manifest_names(tiny_dataset, tmp_path):
    """A folder checked in full (no checksums) whose split lost label_seen is refused, naming it."""
    folder = tmp_path / "d"
    shutil.copytree(tiny_dataset, folder)
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest.pop("files")
    manifest.pop("schema_hash")
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=1))
    verify(folder)
    path = folder / "val.parquet"
    pd.read_parquet(path).drop(columns=["label_seen"]).to_parquet(path, index=False)
    with pytest.raises(DatasetError, match="label_seen"):
        verify(folder)


def test_a_format_this_code_does_not_know_is_refused(tiny_dataset, tmp_path):
    folder = tmp_path / "d"
    shutil.copytree(tiny_dataset, folder)
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["format"] = 3
    manifest["schema_hash"] = integrity.schema_hash(manifest)
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=1))
    with pytest.raises(DatasetError, match="format 3; this walkbench reads formats 1, 2"):
        verify(folder)
