"""The registry refuses plugins that cannot work, in one line naming them, and never shadows silently."""

import pytest

from walkbench.cli import main
from walkbench.estimators import registry

GOOD = """
from walkbench.estimators.mean import Mean


class Good(Mean):
    name = "{name}"
"""

NO_BASE = """
class Loose:
    name = "loose"

    def predict(self, X):
        return X
"""

NO_FIT = """
from walkbench.estimators.base import BaseEstimator


class Lazy(BaseEstimator):
    def predict(self, X, return_std=False):
        return X
"""


def test_a_plugin_named_like_a_builtin_is_refused_and_listed(install_plugin, capsys):
    install_plugin("wb-shadow", {"wb_shadow.py": GOOD.format(name="lstm")}, {"lstm": "wb_shadow:Good"})
    assert registry.available()["lstm"] == registry.BUILTIN["lstm"]
    [conflict] = registry.conflicts("lstm")
    assert conflict.target == "wb_shadow:Good" and "shadows the built-in 'lstm'" in conflict.refused
    assert main(["list"]) == 0
    listed = capsys.readouterr().out
    assert "wb_shadow:Good (from wb-shadow)  refused: shadows the built-in 'lstm'" in listed


def test_two_plugins_of_one_name_the_second_is_refused(install_plugin):
    install_plugin("wb-first", {"wb_first.py": GOOD.format(name="twin")}, {"twin": "wb_first:Good"})
    install_plugin("wb-second", {"wb_second.py": GOOD.format(name="twin")}, {"twin": "wb_second:Good"})
    first, second = [p for p in registry.plugins() if p.name == "twin"]
    assert first.refused is None and "already taken" in second.refused
    assert registry.available()["twin"] == first.target


def test_a_shadowing_plugin_warns_on_check_estimator(install_plugin, capsys, monkeypatch):
    install_plugin("wb-shadow2", {"wb_shadow2.py": GOOD.format(name="mean")}, {"mean": "wb_shadow2:Good"})
    import walkbench.check

    monkeypatch.setattr(walkbench.check, "check", lambda name: (["check_x"], []))
    assert main(["check-estimator", "mean"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bench: warning: plugin estimator 'mean' (wb_shadow2:Good")
    assert "shadows the built-in 'mean'" in err[0]


@pytest.mark.parametrize(
    "command", [["check-estimator", "{name}"], ["run", "--estimator", "{name}", "--profile", "quick", "--trials", "1"]]
)
@pytest.mark.parametrize(
    "modules, target, needle",
    [
        ({"wb_nobase.py": NO_BASE}, "wb_nobase:Loose", "does not subclass walkbench.estimators.base.BaseEstimator"),
        ({"wb_nofit.py": NO_FIT}, "wb_nofit:Lazy", "no class attribute `name`; no method `fit`"),
        ({"wb_broken.py": "import no_such_module_here\n"}, "wb_broken:X", "does not import: ModuleNotFoundError"),
        ({"wb_noattr.py": "X = 1\n"}, "wb_noattr:Missing", "wb_noattr has no attribute 'Missing'"),
        ({"wb_notclass.py": "def make():\n    pass\n"}, "wb_notclass:make", "it is a function, not a class"),
    ],
)
def test_a_plugin_that_does_not_conform_is_one_line_and_exit_2(
    install_plugin, capsys, command, modules, target, needle, tmp_path
):
    name = target.split(":")[0].removeprefix("wb_")
    install_plugin(f"wb-{name}", modules, {name: target})
    argv = [part.format(name=name) for part in command]
    if argv[0] == "run":
        argv += ["--out", str(tmp_path / "never")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"plugin estimator '{name}' ({target}, from wb-{name})" in err[0] and needle in err[0]
    assert not (tmp_path / "never").exists()


def test_a_shadowing_plugin_warns_on_run(install_plugin, capsys):
    install_plugin("wb-shadow3", {"wb_shadow3.py": GOOD.format(name="svm")}, {"svm": "wb_shadow3:Good"})
    assert main(["run", "--estimator", "svm", "--trials", "0"]) == 2  # refused before any work
    warning, error = capsys.readouterr().err.strip().splitlines()
    assert (
        warning.startswith("bench: warning: plugin estimator 'svm' (wb_shadow3:Good") and "is the built-in" in warning
    )
    assert error.startswith("bench: error: trials")
