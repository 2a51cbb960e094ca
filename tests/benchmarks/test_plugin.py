"""A third-party estimator package: installed into a folder on the path, it is listed, checked and run."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = ROOT / "examples" / "plugin"

FAILING = '''
from estimators.mean import Mean


class Exploding(Mean):
    name = "explode"

    def fit(self, train, val):
        raise RuntimeError("the plugin blew up on purpose")
'''


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory):
    """``pip install`` the example plugin into a private folder, plus a failing plugin's entry point."""
    target = tmp_path_factory.mktemp("plugins")
    source = tmp_path_factory.mktemp("plugin-source") / "plugin"
    shutil.copytree(PLUGIN, source)  # pip builds in the source folder: keep the repository clean
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(source)], check=True, capture_output=True)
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
    return subprocess.run([sys.executable, "-m", "benchmarks.cli", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=300)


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
    assert document["test"]["slope"]["std"] < 1.0  # it learns something


def test_a_plugin_that_raises_in_fit_is_named_and_leaves_nothing(plugin_path, tmp_path):
    out = tmp_path / "explode-run"
    result = _bench(plugin_path, "run", "--estimator", "explode", "--profile", "quick", "--trials", "1",
                    "--out", out)
    assert result.returncode == 1
    assert "plugin estimator 'explode'" in result.stderr and "blew up" in result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists() and not list(tmp_path.glob(".explode-run*"))
