"""A dataset folder is checked on every load: file checksums, the manifest's schema, old folders in full."""

import json
import os
import shutil
from pathlib import Path

import pytest

from tests.helpers import one_line
from walkbench.cli import main
from walkbench.simulation import dataset
from walkbench.simulation.dataset import generate, load_manifest, make_config, verify
from walkbench.simulation.errors import ConfigError, DatasetError


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    return generate(
        make_config("quick", episodes=3, seconds=2.0, seed=5), tmp_path_factory.mktemp("made") / "d", jobs=1
    )


@pytest.fixture()
def folder(generated, tmp_path):
    """A test's own copy of one generated dataset, every file and marker as generate wrote them."""
    return Path(shutil.copytree(generated, tmp_path / "d"))


def _edit_manifest(folder, change):
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text())
    change(manifest)
    path.write_text(json.dumps(manifest, indent=1))


def test_the_manifest_records_a_checksum_per_file_and_a_schema_hash(folder):
    manifest = load_manifest(folder)
    assert set(manifest["files"]) == {"train.parquet", "val.parquet", "test.parquet"}
    assert all(len(digest) == 64 for digest in manifest["files"].values())
    assert {"features", "labels", "meta", "config", "key"} <= set(manifest["schema_hash"])
    assert verify(folder)["hash"] == manifest["hash"]


def test_a_same_size_byte_flip_with_its_mtime_kept_is_caught_every_time(folder):
    verify(folder)
    verify(folder)  # a second load must not trust the first
    path = folder / "train.parquet"
    stat = path.stat()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert path.stat().st_size == stat.st_size
    with pytest.raises(DatasetError, match="train.parquet does not match the checksum"):
        verify(folder)


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda m: m["features"][0].update(name="renamed"), "features"),
        (lambda m: m["features"][0].update(group="forces"), "features"),
        (lambda m: m["features"][-1].update(unit="furlong"), "features"),
        (lambda m: m["labels"].reverse(), "labels"),
        (lambda m: m["config"].update(seed=99), "config"),
        (lambda m: m.update(key="0" * 16), "key"),
    ],
)
def test_an_edited_manifest_is_caught_naming_what_differs(folder, change, needle):
    _edit_manifest(folder, change)
    with pytest.raises(DatasetError, match=f"changed after it was written \\({needle}"):
        verify(folder)


def test_an_edited_manifest_is_one_line_and_exit_2_for_bench_run(capsys, folder):
    _edit_manifest(folder, lambda m: [f.update(group="forces") for f in m["features"] if f["group"] == "state"])
    code = main(["run", "--estimator", "mean", "--profile", "quick", "--data", str(folder), "--features", "state"])
    err = capsys.readouterr().err
    assert code == 2 and "features" in err and one_line(err)


def _as_old_folder(folder):
    """A folder as written before checksums: no files, no schema_hash."""
    _edit_manifest(folder, lambda m: (m.pop("files"), m.pop("schema_hash")))


def test_a_folder_from_before_checksums_still_loads_with_the_full_check(folder):
    _as_old_folder(folder)
    before = (folder / "manifest.json").read_bytes()
    assert verify(folder)["hash"]
    assert (folder / "manifest.json").read_bytes() == before  # not rewritten
    assert not (folder / ".verified").exists()


def test_a_folder_from_before_checksums_is_checked_in_full_each_time(folder):
    _as_old_folder(folder)
    verify(folder)
    frame = dataset.load_split(folder, "val")
    frame.loc[1, "compliance"] += 1.0
    frame.to_parquet(folder / "val.parquet", index=False)
    with pytest.raises(DatasetError, match="hash"):
        verify(folder)


def test_a_renamed_feature_in_an_old_folder_is_caught_by_the_columns(folder):
    _as_old_folder(folder)
    _edit_manifest(folder, lambda m: m["features"][3].update(name="no_such_column"))
    with pytest.raises(DatasetError, match="no_such_column"):
        verify(folder)


@pytest.mark.parametrize("key, value", [("group", "forces"), ("unit", "furlong")])
def test_a_changed_group_or_unit_in_an_old_folder_is_caught(folder, key, value):
    _as_old_folder(folder)
    _edit_manifest(folder, lambda m: m["features"][0].update({key: value}))
    with pytest.raises(DatasetError, match=f"torso_vx has {key} '{value}'"):
        verify(folder)


@pytest.mark.parametrize(
    "change",
    [
        lambda m: m.update(features="all of them"),
        lambda m: m.update(splits=[]),
        lambda m: m["splits"]["train"].update(samples="many"),
        lambda m: m.update(files=["train.parquet"]),
        lambda m: m.update(schema_hash="x"),
    ],
)
def test_malformed_manifest_entries_are_dataset_errors(folder, change):
    _edit_manifest(folder, change)
    with pytest.raises(DatasetError):
        verify(folder)


def test_a_dataset_in_which_every_walk_fell_is_refused_and_nothing_is_written(tmp_path):
    with pytest.raises(ConfigError, match="no usable data: 3 of 3 walks fell"):
        generate(make_config("quick", episodes=3, seconds=2.0, stiffness=(1.0, 2.0)), tmp_path / "out", jobs=1)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda m: m.update(files={}), "files"),  # caught by the schema hash, and by the files check below
        (lambda m: m["files"].pop("train.parquet"), "files"),
        (lambda m: m["files"].update({"train.parquet": None}), "files"),
        (lambda m: m.pop("schema_hash"), "no schema_hash"),
    ],
)
def test_a_manifest_cannot_switch_its_checks_off(folder, change, needle):
    """Emptying the checksum list, or dropping the schema hash, does not let a flipped byte through."""
    path = folder / "train.parquet"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    _edit_manifest(folder, change)
    with pytest.raises(DatasetError, match=needle):
        verify(folder)


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda m: m["falls"].update(count=float("nan")), "falls"),
        (lambda m: m.update(format=999), "format"),
        (lambda m: m.update(walks="x"), "walks"),
        (lambda m: m["physics"].update(gravity=1.62), "physics"),
        (lambda m: m.update(extra={"mine": 1}), "extra"),
        (lambda m: m.pop("code_version"), "code_version"),
    ],
)
def test_every_manifest_entry_is_covered_by_its_schema_hash(folder, change, needle):
    _edit_manifest(folder, change)
    with pytest.raises(DatasetError, match=f"changed after it was written \\(.*{needle}"):
        verify(folder)


def test_the_files_check_wants_every_split_whatever_the_schema_hash_says(folder):
    """The second layer alone: a manifest rewritten with a matching schema_hash but fewer checksums."""
    from walkbench.simulation import integrity

    def drop_train(manifest):
        manifest["files"].pop("train.parquet")
        manifest["schema_hash"] = integrity.schema_hash(manifest)

    _edit_manifest(folder, drop_train)
    with pytest.raises(DatasetError, match="files must give a sha256"):
        verify(folder)


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda m: m["config"]["sim"]["terrain"].update(stiffness=[2900.0, 3000.0]), "labels outside its config's"),
        (lambda m: m["config"]["sim"]["terrain"].update(slope_max=-1.0), "its config is not one walkbench writes"),
        (lambda m: m["config"]["sim"]["body"].update(dt=0), "its config is not one walkbench writes"),
        (lambda m: m["physics"].update(mu=0.1), "its physics are not its config's"),
        (lambda m: m["walks"][0].update(samples=7), "walk list does not match"),
        (lambda m: m["walks"].pop(), "walk list does not have the config's 3 walks"),
    ],
)
def test_a_folder_without_checksums_whose_manifest_was_edited_is_refused(folder, edit, needle):
    """Without checksums the content hash vouches for the data only: what the manifest says of it
    (config, physics, walk list) is checked against the data and itself."""
    _as_old_folder(folder)
    _edit_manifest(folder, edit)
    with pytest.raises(DatasetError, match=needle):
        verify(folder)
