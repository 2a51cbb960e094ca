"""Estimators by name, registered as ``"module:Class"`` strings and imported only when used.

Built-ins are listed here; a third-party package adds its own through the entry-point group
``walkbench.estimators`` (``name = "package.module:Class"``) and then appears in ``bench list`` and
works with ``bench run --estimator NAME``. Listing never imports an estimator (nor torch).
"""
from __future__ import annotations

import importlib
from importlib import metadata

ENTRY_POINT_GROUP = "walkbench.estimators"

BUILTIN: dict[str, str] = {
    "lstm": "estimators.lstm:LSTM",
    "gru": "estimators.gru:GRU",
    "mlp": "estimators.mlp:MLP",
    "ekf": "estimators.ekf:EKF",
    "svm": "estimators.svm:SVM",
    "mean": "estimators.mean:Mean",
}


class UnknownEstimator(KeyError):
    def __str__(self) -> str:
        return self.args[0]


def _plugins() -> dict[str, str]:
    found = {}
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found[entry.name] = entry.value
    return found


def available() -> dict[str, str]:
    """Every known estimator: name -> ``"module:Class"``; built-ins first, then plugins."""
    names = dict(BUILTIN)
    for name, target in _plugins().items():
        names.setdefault(name, target)
    return names


def is_builtin(name: str) -> bool:
    return name in BUILTIN


def load(name: str):
    """The estimator class registered under ``name``."""
    names = available()
    if name not in names:
        raise UnknownEstimator(f"unknown estimator {name!r}; known: {', '.join(names)}")
    return resolve(names[name])


def resolve(target: str):
    """Import ``"module:Class"``."""
    module_name, _, attribute = target.partition(":")
    module = importlib.import_module(module_name)
    obj = module
    for part in attribute.split("."):
        obj = getattr(obj, part)
    return obj
