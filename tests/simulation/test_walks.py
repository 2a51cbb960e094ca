"""An interrupted generation keeps its finished walks; a rerun does only the rest, to the same hash."""

import numpy as np
import pytest

from walkbench.simulation import dataset
from walkbench.simulation.dataset import generate, load_manifest, make_config, walk_store
from walkbench.simulation.errors import GenerationInterrupted
from walkbench.simulation.walks import WalkStore


def _config():
    return make_config("quick", episodes=4, seconds=1.5, seed=3)


def _interrupt_after(monkeypatch, k):
    """Make the k-th kept walk the last: an interrupt arrives right after it is saved."""
    real, saved = WalkStore.save, []

    def save(self, walk):
        real(self, walk)
        saved.append(walk["episode"])
        if len(saved) == k:
            raise KeyboardInterrupt

    monkeypatch.setattr(WalkStore, "save", save)
    return saved


def test_an_interrupted_generation_resumes_to_the_same_hash(monkeypatch, tmp_path):
    monkeypatch.setenv("WALKBENCH_CACHE", str(tmp_path / "cache"))
    config = _config()
    whole = load_manifest(generate(config, tmp_path / "whole"))
    assert not walk_store(config).folder.exists()  # removed once the dataset is written

    with monkeypatch.context() as patch:
        _interrupt_after(patch, 2)
        with pytest.raises(GenerationInterrupted) as info:
            generate(config, tmp_path / "resumed")
    assert (info.value.kept, info.value.total) == (2, 4)
    assert not (tmp_path / "resumed").exists()  # the dataset folder appears only when complete
    store = walk_store(config)
    assert store.count() == 2 and info.value.folder == store.folder

    simulated, real = [], dataset.simulate_walk
    monkeypatch.setattr(dataset, "simulate_walk", lambda *a: simulated.append(a[3]) or real(*a))
    messages = []
    resumed = load_manifest(generate(config, tmp_path / "resumed", log=messages.append))
    assert sorted(simulated) == [2, 3]  # walks 0 and 1 were kept (jobs=1 runs them in order)
    assert any("resuming: 2 of 4" in m for m in messages)
    assert resumed["hash"] == whole["hash"]
    assert resumed["walks"] == whole["walks"]
    assert not store.folder.exists()


@pytest.mark.parametrize("damage", ["truncate", "garbage", "wrong-episode", "wrong-shape"])
def test_a_broken_kept_walk_is_simulated_again(monkeypatch, tmp_path, damage):
    config = _config()
    store = WalkStore(tmp_path / "walks", n_features=45, n_labels=2)
    walk = dataset.simulate_walk(config.sim, 0.5, config.seed, 1)
    store.save(walk)
    loaded = store.load(1)
    assert loaded is not None
    for key, value in walk.items():
        assert np.array_equal(loaded[key], value) if isinstance(value, np.ndarray) else loaded[key] == value
        assert getattr(loaded[key], "dtype", None) == getattr(value, "dtype", None)
    path = store.path(1)
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[:200])
    elif damage == "garbage":
        path.write_bytes(b"not a zip file at all")
    elif damage == "wrong-episode":
        store.save({**walk, "episode": 2})
        store.path(2).replace(path)
    else:
        store.save({**walk, "features": walk["features"][:, :10]})
    damaged = path.read_bytes()
    assert store.load(1) is None  # simulated again
    if damage == "wrong-shape":
        assert not path.exists()  # walkbench's own file: removed
    else:
        # Changed by hand, so no longer the file walkbench recorded writing: left as it is, and the
        # walk simulated again is not kept over it.
        assert path.read_bytes() == damaged
        store.save(walk)
        assert path.read_bytes() == damaged


def test_a_walk_cache_folder_walkbench_did_not_write_is_refused_before_any_walk(monkeypatch, tmp_path):
    from walkbench.simulation.errors import ConfigError

    monkeypatch.setenv("WALKBENCH_CACHE", str(tmp_path / "cache"))
    config = dataset.make_config("quick", episodes=3, seconds=1.0)
    folder = dataset.walk_store(config).folder
    folder.mkdir(parents=True)
    (folder / "walk-00000.npz").write_text("the user's")  # named like a kept walk, written by nobody here
    monkeypatch.setattr(dataset, "simulate_walk", lambda *a: pytest.fail("a walk was simulated"))
    with pytest.raises(ConfigError, match="the walk cache"):
        dataset.generate(config, tmp_path / "out", jobs=1)
    assert (folder / "walk-00000.npz").read_text() == "the user's"
