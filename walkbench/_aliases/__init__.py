"""The names walkbench was imported by before it had one namespace, kept as aliases that warn.

``estimators``, ``simulation`` and ``benchmarks`` (with its three old modules ``benchmarks.runner``,
``benchmarks.data`` and ``benchmarks.spec``) each stand for a module of ``walkbench``. An alias
module holds nothing of its own: every attribute read on it is read on the module it stands for, so
``estimators.base.BaseEstimator`` is ``walkbench.estimators.base.BaseEstimator`` itself and a
plugin's subclass is the class walkbench checks against. Importing an alias warns once per name
(``DeprecationWarning``, naming the new import). They are removed in walkbench ``REMOVED_IN``.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import types
import warnings
from typing import Any

#: The release that removes the aliases.
REMOVED_IN = "0.3"

#: Old top-level name -> the walkbench module it stands for (its submodules follow by name).
PREFIXES = {"estimators": "walkbench.estimators", "simulation": "walkbench.simulation", "benchmarks": "walkbench"}
#: Old modules whose new home has another name.
RENAMED = {
    "benchmarks.runner": "walkbench",  # run and evaluate: the Python API
    "benchmarks.data": "walkbench.harness.data",
    "benchmarks.spec": "walkbench.harness.spec",
}


def new_name(old: str) -> str:
    """The walkbench module an old module name stands for."""
    if old in RENAMED:
        return RENAMED[old]
    top, dot, rest = old.partition(".")
    return PREFIXES[top] + dot + rest


def stand_in(alias: types.ModuleType) -> None:
    """Make ``alias`` (an old name's module, being imported) read through to its walkbench module,
    warn, and let its submodules be imported by their old names too."""
    real = importlib.import_module(new_name(alias.__name__))
    _warn(alias.__name__)
    alias.__getattr__ = lambda name: getattr(real, name)  # type: ignore[method-assign]
    alias.__dir__ = lambda: dir(real)  # type: ignore[method-assign]
    alias.__doc__ = real.__doc__
    if hasattr(real, "__path__") and not hasattr(alias, "__path__"):
        alias.__path__ = []  # a package: its submodules are found by _OldNames
    if not any(isinstance(f, _OldNames) for f in sys.meta_path):
        sys.meta_path.insert(0, _OldNames())


def _warn(old: str) -> None:
    # stacklevel 4: this function, stand_in, the alias's loader, then the importing line (the
    # import system's own frames are skipped by warnings).
    warnings.warn(
        f"'{old}' is deprecated and goes in walkbench {REMOVED_IN}: import '{new_name(old)}' instead",
        DeprecationWarning,
        stacklevel=4,
    )


class _OldNames(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds ``estimators.base`` and the like: a module that stands in for its walkbench module."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        top = fullname.partition(".")[0]
        if top not in PREFIXES or "." not in fullname:
            return None  # the top-level names are packages on disk that call stand_in themselves
        try:
            real = importlib.util.find_spec(new_name(fullname))
        except ModuleNotFoundError:
            return None
        if real is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, self, is_package=real.submodule_search_locations is not None)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType | None:
        return None  # a plain module, filled in by exec_module

    def exec_module(self, module: types.ModuleType) -> None:
        stand_in(module)
