"""Shared test set-up: a private cache folder, so tests never touch the user's cache, removed when
the session ends (a test run leaves nothing behind in the temporary folder), and one OpenMP thread.
Under pytest-xdist each worker process makes its own folder, so workers never share a cache."""

import os
import shutil
import tempfile

import pytest

_CACHE: list[str] = []  # the folder this session made


def pytest_configure(config):
    # One OpenMP thread for torch and numpy unless the caller sets another count: the tests' models are
    # tiny, so a second thread buys nothing on a quiet machine, and on a loaded one two threads each
    # fighting for a core made the networks' conformance tests half again as slow (measured on 2 cores).
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    folder = tempfile.mkdtemp(prefix="walkbench-test-cache-")
    _CACHE.append(folder)
    os.environ["WALKBENCH_CACHE"] = folder


def pytest_unconfigure(config):
    while _CACHE:
        shutil.rmtree(_CACHE.pop(), ignore_errors=True)


@pytest.fixture(autouse=True)
def _short_connect_timeout(monkeypatch):
    """A dask scheduler that does not answer is given up after 1 s, not the 5 s a real network gets:
    the tests' dead addresses are on this machine, where a refusal is immediate."""
    from walkbench.simulation import parallel

    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 1)


@pytest.fixture(scope="session")
def tiny_dataset():
    """A small dataset in the test cache, made once: 3 walks of 4 s."""
    from walkbench.simulation.dataset import generate, make_config

    return generate(make_config("quick", episodes=3, seconds=4.0, seed=11))


@pytest.fixture(scope="session")
def as_format_1(tiny_dataset):
    """``as_format_1(target, keep_checksums=True)``: ``tiny_dataset`` copied to ``target`` and rewritten
    as the format-1 writer left it: no stance labels, no label_seen, a manifest without
    ``label_columns``; hash, checksums and schema hash remade (``keep_checksums=False``: an older
    folder still, without checksums, which ``verify`` reads in full)."""
    import json
    import shutil

    import pandas as pd

    from walkbench.simulation import integrity
    from walkbench.simulation.dataset import SPLITS, content_hash

    new_columns = ["slope_stance", "compliance_stance", "label_seen"]

    def rewrite(target, keep_checksums: bool = True):
        shutil.copytree(tiny_dataset, target)
        manifest = json.loads((target / "manifest.json").read_text())
        frames = {}
        for split in SPLITS:
            frame = pd.read_parquet(target / f"{split}.parquet").drop(columns=new_columns)
            frame.to_parquet(target / f"{split}.parquet", index=False)
            frames[split] = frame
        manifest["format"] = 1
        manifest.pop("label_columns")
        manifest["meta"] = [m for m in manifest["meta"] if m != "label_seen"]
        manifest["hash"] = content_hash(frames)
        manifest.pop("schema_hash")
        if keep_checksums:
            manifest["files"] = {f"{s}.parquet": integrity.file_sha256(target / f"{s}.parquet") for s in SPLITS}
            manifest["schema_hash"] = integrity.schema_hash(manifest)
        else:
            manifest.pop("files")
        (target / "manifest.json").write_text(json.dumps(manifest, indent=1))
        return target

    return rewrite


@pytest.fixture(scope="session")
def tiny_run_flags():
    """``bench run`` flags for a run of seconds on ``tiny_dataset``: window 5, one trial of one short
    epoch (a network's first epoch of 2 batches)."""
    return [
        "--profile",
        "quick",
        "--window",
        "5",
        "--trials",
        "1",
        "--epochs",
        "1",
        "--param",
        "batches_per_epoch=2",
        "--param",
        "val_windows=16",
    ]


@pytest.fixture(scope="session")
def tiny_mlp_run(tmp_path_factory, tiny_dataset, tiny_run_flags):
    """An MLP run (its calibrated predictive sigma, both targets) on ``tiny_dataset``, made once;
    tests that change a run work on a copy."""
    from walkbench.cli import main

    out = tmp_path_factory.mktemp("mlp") / "run"
    assert main(["run", "--estimator", "mlp", *tiny_run_flags, "--data", str(tiny_dataset), "--out", str(out)]) == 0
    return out


#: Small settings for end-to-end runs: networks 8 wide for one short epoch, the EKF with one model
#: calibrated on 200 windows.
NETWORK_SMALL = ("--width", "8", "--epochs", "1", "--param", "batches_per_epoch=4", "--param", "val_windows=64")
SMALL = {
    "ekf": ("--param", "n_models=1", "--param", "calibration_windows=200"),
    "rocket": ("--param", "num_kernels=168", "--param", "max_train=500"),
}


@pytest.fixture(scope="session")
def small_settings():
    """``small_settings(name)``: the ``bench run`` flags that make a run of estimator ``name`` small and fast
    (the full-width networks run in the conformance test of the thesis's LSTM and in ``slow`` tests)."""
    from walkbench.estimators import registry

    def flags(name: str) -> tuple[str, ...]:
        return NETWORK_SMALL if registry.load(name).trains_in_epochs else SMALL.get(name, ())

    return flags


@pytest.fixture(scope="session")
def accepted_window():
    """``accepted_window(name, shortest=5)``: the shortest window from ``shortest`` up that estimator
    ``name`` does not decline (the TCN's convolutions and MiniRocket's kernels need longer ones)."""
    from walkbench.estimators import registry
    from walkbench.harness.spec import RunSpec

    def window(name: str, shortest: int = 5) -> int:
        cls = registry.load(name)
        estimator = cls(**cls.test_params())
        specs = (RunSpec(estimator=name, window=w, width=8).to_dict() for w in range(shortest, 100))
        return next(spec["window"] for spec in specs if not estimator.skip(spec)[0])

    return window


def write_distribution(folder, dist: str, modules: dict, entry_points: dict, version: str = "0.1"):
    """An installed distribution in ``folder``, as pip would leave it: the modules (``{"pkg/__init__.py":
    source}``), a dist-info with METADATA, ``walkbench.estimators`` entry points and a RECORD."""
    from pathlib import Path

    folder = Path(folder)
    for name, source in modules.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(source)
    info = folder / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    lines = "".join(f"{name} = {target}\n" for name, target in entry_points.items())
    (info / "entry_points.txt").write_text(f"[walkbench.estimators]\n{lines}")
    records = [*modules, f"{info.name}/METADATA", f"{info.name}/entry_points.txt", f"{info.name}/RECORD"]
    (info / "RECORD").write_text("".join(f"{r},,\n" for r in records))
    return folder


@pytest.fixture
def install_plugin(tmp_path, monkeypatch):
    """``install_plugin(dist, modules, entry_points)``: a fake plugin distribution in a private folder
    on ``sys.path`` (``write_distribution``); returns that folder."""
    folder = tmp_path / "site"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))

    def install(dist, modules, entry_points, version="0.1"):
        write_distribution(folder, dist, modules, entry_points, version)
        import importlib

        importlib.invalidate_caches()
        return folder

    return install


class _Processes:
    """Live processes, read from /proc: a command's descendants, and whether one still runs."""

    @staticmethod
    def descendants(pid: int) -> set[int]:
        """Process ids of every live descendant of ``pid``, read from /proc."""
        import os

        parents: dict[int, list[int]] = {}
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                try:
                    with open(f"/proc/{entry}/stat") as handle:
                        fields = handle.read().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                if fields[0] != "Z":
                    parents.setdefault(int(fields[1]), []).append(int(entry))
        found, todo = set(), [pid]
        while todo:
            for child in parents.get(todo.pop(), []):
                if child not in found:
                    found.add(child)
                    todo.append(child)
        return found

    @staticmethod
    def alive(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat") as handle:
                return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False


@pytest.fixture
def processes():
    return _Processes
