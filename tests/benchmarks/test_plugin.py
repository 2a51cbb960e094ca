"""A third-party estimator package: installed into a folder on the path, it is listed, checked and run."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = ROOT / "examples" / "plugin"

FAILING = """
from walkbench.estimators.mean import Mean


class Exploding(Mean):
    name = "explode"

    def fit(self, train, val):
        raise RuntimeError("the plugin blew up on purpose")
"""


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory):
    """``pip install`` the example plugin into a private folder, plus a failing plugin's entry point."""
    target = tmp_path_factory.mktemp("plugins")
    source = tmp_path_factory.mktemp("plugin-source") / "plugin"
    shutil.copytree(PLUGIN, source)  # pip builds in the source folder: keep the repository clean
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(source),
        ],
        check=True,
        capture_output=True,
    )
    (target / "wb_exploding.py").write_text(FAILING)
    info = target / "wb_exploding-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: wb-exploding\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[walkbench.estimators]\nexplode = wb_exploding:Exploding\n")
    return target


def _bench(plugin_path, *args, cache=None):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(plugin_path), str(ROOT)]))
    if cache:
        env["WALKBENCH_CACHE"] = str(cache)
    return subprocess.run(
        [sys.executable, "-m", "walkbench.cli", *map(str, args)], capture_output=True, text=True, env=env, timeout=300
    )


def _truth_spread(run, target: str) -> float:
    """The test labels' spread (normalised): the error sigma of predicting the training mean, 0 (on the quick
    profile 1.37 for slope; the example plugins reach 0.59 and 0.75)."""
    import pandas as pd

    return float(pd.read_parquet(run / "predictions.parquet")[f"{target}_true"].std(ddof=0))


def test_plugin_is_listed_checked_and_run(plugin_path, tmp_path):
    listed = _bench(plugin_path, "list")
    assert listed.returncode == 0 and "ridge" in listed.stdout and "plugin" in listed.stdout
    checked = _bench(plugin_path, "check-estimator", "ridge")
    assert checked.returncode == 0, checked.stderr
    assert "checks passed" in checked.stdout
    out = tmp_path / "ridge-run"
    ran = _bench(plugin_path, "run", "--estimator", "ridge", "--profile", "quick", "--trials", "1", "--out", out)
    assert ran.returncode == 0, ran.stderr
    document = json.loads((out / "metrics.json").read_text())
    assert document["estimator"]["class"] == "walkbench_ridge:Ridge"
    assert document["estimator"]["not_applicable"] == ["width"]  # no width parameter, nothing in ignores
    assert document["test"]["slope"]["std"] < 0.7 * _truth_spread(out, "slope")  # it learns something


def test_a_plugin_that_raises_in_fit_is_named_and_leaves_nothing(plugin_path, tmp_path):
    out = tmp_path / "explode-run"
    result = _bench(plugin_path, "run", "--estimator", "explode", "--profile", "quick", "--trials", "1", "--out", out)
    assert result.returncode == 1
    assert "plugin estimator 'explode'" in result.stderr and "blew up" in result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists() and not list(tmp_path.glob(".explode-run*"))


OLD_STYLE = '''
"""A plugin written against the contract as it was first published: nothing newer is used."""
import numpy as np

from walkbench.estimators.base import BaseEstimator, load_arrays, save_arrays
from walkbench.estimators.windows import iter_windows


class LastStep(BaseEstimator):
    name = "laststep"
    ignores = ("width",)

    def __init__(self, *, alpha: float = 1.0, seed: int = 0):
        self.alpha = alpha
        self.seed = seed

    @classmethod
    def test_params(cls):
        return {"alpha": 2.0}

    def skip(self, spec):
        if spec["features"] == "state":
            return True, "needs the foot forces"
        return False, None

    def fit(self, train, val):
        x = np.asarray(train.X[np.arange(len(train))][:, -1], dtype=np.float64)
        self.coef_ = np.linalg.solve(x.T @ x + self.alpha * np.eye(x.shape[1]), x.T @ train.y)
        self.fitted_ = True
        return self

    def predict(self, X, return_std=False):
        self._check_fitted()
        if return_std:
            raise NotImplementedError
        return np.concatenate([c[:, -1].astype(np.float64) @ self.coef_ for c in iter_windows(X)])

    def _save_state(self, folder):
        save_arrays(folder / "coef.npz", coef=self.coef_)
        return {}

    def _load_state(self, folder, state):
        self.coef_ = load_arrays(folder / "coef.npz")["coef"]
'''


def test_an_old_style_plugin_is_checked_and_run(install_plugin, tmp_path, capsys):
    from walkbench.cli import main

    install_plugin("wb-laststep", {"wb_laststep.py": OLD_STYLE}, {"laststep": "wb_laststep:LastStep"})
    assert main(["check-estimator", "laststep"]) == 0
    checked = capsys.readouterr().out
    assert "10 checks passed" in checked and "declined: features=state (needs the foot forces)" in checked
    out = tmp_path / "laststep-run"
    assert main(["run", "--estimator", "laststep", "--profile", "quick", "--trials", "1", "--out", str(out)]) == 0
    document = json.loads((out / "metrics.json").read_text())
    trial = document["trials"][0]
    assert trial["history"] == {} and trial["epochs"] is None and trial["best_epoch"] is None
    assert trial["best_val_loss"] == trial["val_loss_last_step"]  # no best_val_loss_: the runner's own
    assert document["test"]["slope"]["std"] < 0.7 * _truth_spread(out, "slope")
    # It has no sigma: the sigma metrics are null, each with the reason, and the run went on.
    for target in ("slope", "compliance"):
        for key in ("nll", "z_std", "coverage_68", "coverage_95"):
            assert document["test"][target][key] is None
            assert "no predictive sigma" in document["notes"][f"{target}.{key}"]
    assert "slope_sigma" not in pd.read_parquet(out / "predictions.parquet").columns


PACKAGE = {
    "wb_versioned/__init__.py": "from .model import Versioned\n",
    "wb_versioned/model.py": (
        "from walkbench.estimators.mean import Mean\n\n\nclass Versioned(Mean):\n    name = 'versioned'\n"
    ),
    "wb_versioned/helper.py": "SCALE = 1.0\n",
}


def test_the_code_version_of_a_plugin_covers_its_whole_distribution(install_plugin):
    from walkbench.estimators import registry
    from walkbench.harness.versions import code_version

    folder = install_plugin("wb-versioned", PACKAGE, {"versioned": "wb_versioned.model:Versioned"})
    cls = registry.load("versioned")
    before = code_version(cls)
    assert code_version(cls) == before
    (folder / "wb_versioned" / "helper.py").write_text("SCALE = 2.0\n")  # not the class's own file
    after_helper = code_version(cls)
    assert after_helper != before
    metadata_file = folder / "wb_versioned-0.1.dist-info" / "METADATA"
    metadata_file.write_text(metadata_file.read_text().replace("Version: 0.1", "Version: 0.2"))
    assert code_version(cls) != after_helper
