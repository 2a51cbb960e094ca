"""The dataset: splits by walk, determinism across jobs and backends, the cache, atomic writes."""

import json

import pytest

from walkbench.simulation import dataset
from walkbench.simulation.dataset import generate, load_manifest, load_split, make_config, verify
from walkbench.simulation.errors import ConfigError, DatasetError


def _small(**kw):
    values = {"episodes": 4, "seconds": 3.0, "seed": 7}
    values.update(kw)
    return make_config("quick", **values)


def test_manifest_records_what_made_the_data(tiny_dataset):
    manifest = load_manifest(tiny_dataset)
    for key in ("config", "seed", "hash", "features", "labels", "splits", "falls", "code_version"):
        assert key in manifest
    assert manifest["seed"] == 11
    assert manifest["config"]["sim"]["terrain"]["stiffness"] == [1000.0, 3000.0]
    assert manifest["falls"]["count"] == 0
    episodes = [set(manifest["splits"][s]["episodes"]) for s in ("train", "val", "test")]
    assert sum(len(e) for e in episodes) == 3
    assert not (episodes[0] & episodes[1]) and not (episodes[0] & episodes[2]) and not (episodes[1] & episodes[2])
    for split, ids in zip(("train", "val", "test"), episodes):
        frame = load_split(tiny_dataset, split)
        assert set(frame["episode"].unique()) == ids
        assert len(frame) == manifest["splits"][split]["samples"]


def test_split_sizes_follow_80_10_10():
    assert dataset.split_sizes(make_config("quick")) == {"train": 8, "val": 1, "test": 1}
    assert dataset.split_sizes(make_config("paper")) == {"train": 304, "val": 38, "test": 38}


def test_same_seed_same_hash_with_one_or_two_jobs(tmp_path):
    config = _small()
    one = load_manifest(generate(config, tmp_path / "one", jobs=1))
    two = load_manifest(generate(config, tmp_path / "two", jobs=2))
    assert one["hash"] == two["hash"]
    other = load_manifest(generate(_small(seed=8), tmp_path / "other", jobs=1))
    assert other["hash"] != one["hash"]


def test_dask_local_cluster_gives_the_same_data(tmp_path):
    config = _small()
    loky = load_manifest(generate(config, tmp_path / "loky", jobs=1))
    dask = load_manifest(generate(config, tmp_path / "dask", jobs=2, backend="dask"))
    assert dask["hash"] == loky["hash"]


def test_cache_is_keyed_by_config_and_reused(monkeypatch, tmp_path):
    monkeypatch.setenv("WALKBENCH_CACHE", str(tmp_path / "cache"))
    config = _small(seconds=2.0)
    first = generate(config)
    assert first.parent == tmp_path / "cache" / "datasets"
    assert first.name == dataset.config_key(config)
    calls = []
    monkeypatch.setattr(dataset, "_simulate_all", lambda *a, **k: calls.append(a))
    again = generate(config)
    assert again == first and calls == []  # reused, not regenerated


@pytest.mark.parametrize("damage", ["truncate-manifest", "garble-manifest", "truncate-parquet", "drop-parquet"])
def test_a_broken_cached_dataset_is_reported_not_reused(monkeypatch, tmp_path, damage):
    monkeypatch.setenv("WALKBENCH_CACHE", str(tmp_path / "cache"))
    config = _small(seconds=2.0)
    folder = generate(config)
    if damage == "truncate-manifest":
        text = (folder / "manifest.json").read_text()
        (folder / "manifest.json").write_text(text[: len(text) // 2])
    elif damage == "garble-manifest":
        (folder / "manifest.json").write_text(json.dumps({"hash": "x"}))
    elif damage == "truncate-parquet":
        data = (folder / "train.parquet").read_bytes()
        (folder / "train.parquet").write_bytes(data[: len(data) // 2])
    else:
        (folder / "val.parquet").unlink()
    with pytest.raises(DatasetError):
        generate(config)


def test_changed_content_fails_the_hash_check(tmp_path):
    folder = generate(_small(seconds=2.0), tmp_path / "d")
    frame = load_split(folder, "test")
    frame.loc[0, "slope"] += 1.0
    frame.to_parquet(folder / "test.parquet", index=False)
    with pytest.raises(DatasetError, match="test.parquet does not match the checksum"):
        verify(folder)


def test_an_interrupted_generation_leaves_nothing_that_looks_complete(monkeypatch, tmp_path):
    def fail(*args, **kwargs):
        (args[-1] / "train.parquet").write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setattr(dataset, "_write", fail)
    with pytest.raises(KeyboardInterrupt):
        generate(_small(seconds=1.0), tmp_path / "out")
    assert not (tmp_path / "out").exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"episodes": 0}, "episodes"),
        ({"episodes": -3}, "episodes"),
        ({"seconds": 0.0}, "seconds"),
        ({"seconds": -1.0}, "seconds"),
        ({"stiffness": (3000.0, 1000.0)}, "stiffness"),
        ({"slope_max": -1.0}, "slope"),
    ],
)
def test_bad_values_are_config_errors(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        make_config("quick", **kwargs)


def test_unknown_profile_names_the_known_ones():
    with pytest.raises(ConfigError, match="quick, paper"):
        make_config("huge")


def test_out_that_is_a_file_is_refused(tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        generate(_small(), target)


def _read_until(stream, needle, seconds=60.0):
    """Lines of ``stream`` up to and including the first that holds ``needle`` (or until the deadline)."""
    import select
    import time

    lines, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        ready, _, _ = select.select([stream], [], [], 0.2)
        if ready:
            line = stream.readline()
            if not line:
                break
            lines.append(line)
            if needle in line:
                break
    return lines


def test_two_generations_of_one_config_at_once_both_succeed(tmp_path):
    import os
    import subprocess
    import sys

    from walkbench.simulation import lock

    env = {**os.environ, "WALKBENCH_CACHE": str(tmp_path / "cache")}
    config = make_config("quick", episodes=3, seconds=2.0)
    argv = [
        sys.executable,
        "-m",
        "walkbench.cli",
        "data",
        "generate",
        "--profile",
        "quick",
        "--episodes",
        "3",
        "--seconds",
        "2",
        "--jobs",
        "1",
    ]
    lock_path = tmp_path / "cache" / "walks" / f"{dataset.config_key(config)}.lock"
    with lock.exclusive(lock_path):  # both must wait: then one simulates and the other reuses its result
        procs = [
            subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env) for _ in range(2)
        ]
        waited = [_read_until(p.stderr, "waiting") for p in procs]
    results = [(p.communicate(timeout=120), p.returncode) for p in procs]
    assert all("waiting for another generation" in "".join(w) for w in waited), waited
    assert [code for _, code in results] == [0, 0], results
    (out_a, err_a), (out_b, err_b) = (r for r, _ in results)
    assert out_a.splitlines()[0] == out_b.splitlines()[0]  # the same dataset folder
    assert ("reusing" in err_a) != ("reusing" in err_b)  # exactly one simulated
    assert "Traceback" not in err_a + err_b


def test_a_rename_lost_to_the_same_dataset_reuses_it(monkeypatch, tmp_path):
    import contextlib

    from walkbench.simulation import lock

    config = _small(episodes=3, seconds=1.0)
    target = generate(config, tmp_path / "d")
    before = (target / "manifest.json").read_text()
    real, calls = dataset.reusable, []

    def blind_twice(folder, key):  # as if another process wrote the folder after both checks
        calls.append(folder)
        return False if len(calls) <= 2 else real(folder, key)

    monkeypatch.setattr(dataset, "reusable", blind_twice)
    monkeypatch.setattr(lock, "exclusive", lambda *a, **k: contextlib.nullcontext())
    messages = []
    assert generate(config, target, log=messages.append) == target
    assert any("reusing" in m for m in messages)
    assert (target / "manifest.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]  # our copy was discarded


def test_an_unwritable_out_fails_before_any_walk(monkeypatch, tmp_path):
    monkeypatch.setattr(dataset, "_simulate_all", lambda *a, **k: pytest.fail("simulated before the check"))
    (tmp_path / "file").write_text("x")
    for out in ("/proc/walkbench-test", tmp_path / "file" / "sub"):
        with pytest.raises(ConfigError, match="--out"):
            generate(_small(), out)


def test_out_holding_something_else_is_never_written(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match="not a dataset folder"):
        generate(_small(), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_a_complete_dataset_is_reused_from_a_folder_that_cannot_be_written(monkeypatch, tmp_path):
    config = _small(seconds=1.0)
    folder = generate(config, tmp_path / "d", jobs=1)

    def unwritable(path, what="--out"):
        raise ConfigError(f"{what} {path} cannot be written")

    monkeypatch.setattr(dataset.outputs, "check_location", unwritable)
    assert generate(config, folder, jobs=1) == folder  # reading needs no write access
    with pytest.raises(ConfigError, match="cannot be written"):
        generate(_small(seconds=1.0, seed=99), tmp_path / "other", jobs=1)  # new work still checks first
