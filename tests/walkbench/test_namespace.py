"""One installed namespace: ``walkbench`` imports from a folder with its own ``benchmarks/`` and
``simulation/``; the old top-level names are aliases that warn and hand out walkbench's own objects."""

import importlib.metadata
import json
import subprocess
import sys
import textwrap

import pytest

import walkbench


def _python(cwd, code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter started in ``cwd`` (not the checkout): what a user's script sees."""
    return subprocess.run(
        [sys.executable, "-W", "always::DeprecationWarning", "-c", textwrap.dedent(code)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_public_api_and_its_errors_are_on_the_package():
    for name in walkbench.__all__:
        assert getattr(walkbench, name) is not None, name
    assert issubclass(walkbench.ConfigError, walkbench.WalkbenchError)
    assert issubclass(walkbench.ConfigError, ValueError)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        _ = walkbench.nothing


def test_the_distribution_installs_walkbench_and_only_the_deprecated_aliases_beside_it():
    top = set(importlib.metadata.distribution("walkbench").read_text("top_level.txt").split())
    assert top == {"walkbench", "estimators", "simulation", "benchmarks"}


def test_a_user_repository_with_its_own_benchmarks_and_simulation_packages_still_imports_walkbench(tmp_path):
    for name in ("benchmarks", "simulation"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text("MINE = True\n")
    done = _python(
        tmp_path,
        """
        import benchmarks, simulation
        assert benchmarks.MINE and simulation.MINE  # the user's own packages
        from walkbench import load_streamer, run, RunSpec, ConfigError
        from walkbench.estimators.base import BaseEstimator
        from walkbench.simulation.dataset import make_config
        print("ok")
        """,
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
    assert "DeprecationWarning" not in done.stderr


def test_the_old_names_warn_once_each_and_give_walkbench_s_own_objects(tmp_path):
    done = _python(
        tmp_path,
        """
        import json
        from estimators.base import BaseEstimator
        from simulation.dataset import make_config
        from benchmarks import load_streamer
        from benchmarks.runner import run, evaluate
        from benchmarks.data import load_splits
        from benchmarks.spec import RunSpec
        from benchmarks.harness.records import RunResult
        import walkbench, walkbench.estimators.base, walkbench.simulation.dataset, walkbench.harness.records
        same = [
            BaseEstimator is walkbench.estimators.base.BaseEstimator,
            make_config is walkbench.simulation.dataset.make_config,
            load_streamer is walkbench.load_streamer,
            run is walkbench.run and evaluate is walkbench.evaluate,
            load_splits is walkbench.load_splits and RunSpec is walkbench.RunSpec,
            RunResult is walkbench.harness.records.RunResult,
        ]
        print(json.dumps(same))
        """,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == [True] * 6
    warnings = [line for line in done.stderr.splitlines() if "DeprecationWarning" in line]
    # Each warning points at the user's import line and names the new import and the removal.
    assert all(line.startswith("<string>:") and "goes in walkbench 0.3" in line for line in warnings), warnings
    assert any("'estimators.base' is deprecated" in w and "'walkbench.estimators.base'" in w for w in warnings)
    assert any("'benchmarks.runner' is deprecated" in w and "import 'walkbench' instead" in w for w in warnings)
    assert any("'benchmarks.spec' is deprecated" in w and "'walkbench.harness.spec'" in w for w in warnings)


def test_a_plugin_written_against_the_old_base_class_is_a_walkbench_estimator(tmp_path):
    (tmp_path / "old_plugin.py").write_text("from estimators.mean import Mean\n\nclass Old(Mean):\n    name = 'old'\n")
    done = _python(
        tmp_path,
        """
        import warnings
        warnings.simplefilter("ignore", DeprecationWarning)
        from old_plugin import Old
        from walkbench.estimators.base import BaseEstimator
        assert issubclass(Old, BaseEstimator)
        print(Old.__mro__[1].__module__)
        """,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "walkbench.estimators.mean"


@pytest.mark.parametrize("package", ["simulation", "estimators", "harness", "report"])
def test_each_package_s_map_names_every_module_it_holds(package):
    """A newcomer reads a package's docstring first: it names each of its modules."""
    import importlib
    from pathlib import Path

    module = importlib.import_module(f"walkbench.{package}")
    names = sorted(p.stem for p in Path(module.__file__).parent.glob("*.py") if p.stem != "__init__")
    missing = [name for name in names if f"``{name}``" not in (module.__doc__ or "")]
    assert not missing, f"walkbench.{package}'s docstring does not name {missing}"
