"""Estimators by name, registered as ``"module:Class"`` strings and imported only when used.

Built-ins are listed here; a third-party package adds its own through the entry-point group
``walkbench.estimators`` (``name = "package.module:Class"``) and then appears in ``bench list`` and
works with ``bench run --estimator NAME``. Listing never imports an estimator (nor torch).

A name resolves to the built-in first, then to the first plugin found under it; a plugin that a
built-in or an earlier plugin already holds the name of is refused, and ``conflicts`` says so
(never silently). A plugin that fails to import or does not conform raises ``BadPlugin``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from importlib import metadata

from .base import contract_problems

ENTRY_POINT_GROUP = "walkbench.estimators"

BUILTIN: dict[str, str] = {
    "lstm": "walkbench.estimators.lstm:LSTM",
    "gru": "walkbench.estimators.gru:GRU",
    "mlp": "walkbench.estimators.mlp:MLP",
    "tcn": "walkbench.estimators.tcn:TCN",
    "rocket": "walkbench.estimators.rocket:Rocket",
    "ekf": "walkbench.estimators.ekf:EKF",
    "svm": "walkbench.estimators.svm:SVM",
    "mean": "walkbench.estimators.mean:Mean",
}


class UnknownEstimator(KeyError):
    def __str__(self) -> str:
        return self.args[0]


class BadPlugin(ValueError):
    """A plugin's entry point does not give an estimator class (the message names it and why)."""


@dataclass(frozen=True)
class Plugin:
    """One entry point of the group: its name, ``"module:Class"`` and the distribution that declares it."""

    name: str
    target: str
    distribution: str | None
    refused: str | None = None  # why the name does not resolve to it, or None when it does
    dist: metadata.Distribution | None = field(default=None, compare=False, repr=False)

    def label(self) -> str:
        origin = f", from {self.distribution}" if self.distribution else ""
        return f"plugin estimator '{self.name}' ({self.target}{origin})"


def plugins() -> list[Plugin]:
    """Every entry point of the group, in discovery order, each with why it is refused (if it is).
    The same entry point seen twice (one distribution on two path entries) is listed once."""
    found: list[Plugin] = []
    taken: dict[str, Plugin] = {}
    seen: set[tuple[str, str]] = set()
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if (entry.name, entry.value) in seen:
            continue
        seen.add((entry.name, entry.value))
        dist = getattr(entry, "dist", None)
        dist_name = dist.metadata["Name"] if dist is not None else None
        refused = None
        if entry.name in BUILTIN:
            refused = f"shadows the built-in '{entry.name}'"
        elif entry.name in taken:
            refused = f"the name is already taken by {taken[entry.name].label()}"
        declared = Plugin(entry.name, entry.value, dist_name, refused, dist)
        taken.setdefault(entry.name, declared)
        found.append(declared)
    return found


def conflicts(name: str | None = None) -> list[Plugin]:
    """The refused plugins (only those registered under ``name`` when given)."""
    return [p for p in plugins() if p.refused and (name is None or p.name == name)]


def available() -> dict[str, str]:
    """Every known estimator: name -> ``"module:Class"``; built-ins first, then plugins."""
    names = dict(BUILTIN)
    for plugin in plugins():
        if plugin.refused is None:
            names[plugin.name] = plugin.target
    return names


def is_builtin(name: str) -> bool:
    return name in BUILTIN


def plugin(name: str) -> Plugin | None:
    """The plugin ``name`` resolves to, or ``None`` for a built-in or an unknown name."""
    if name in BUILTIN:
        return None
    return next((p for p in plugins() if p.name == name and p.refused is None), None)


def plugin_of(cls) -> Plugin | None:
    """The plugin whose entry point names ``cls`` (``None`` for a built-in or a class not registered)."""
    target = f"{cls.__module__}:{cls.__qualname__}"
    return next((p for p in plugins() if p.target.replace(" ", "") == target and p.refused is None), None)


def load(name: str):
    """The estimator class registered under ``name``; ``BadPlugin`` when a plugin's does not conform."""
    names = available()
    if name not in names:
        raise UnknownEstimator(f"unknown estimator {name!r}; known: {', '.join(names)}")
    if name in BUILTIN:
        return resolve(names[name])
    entry = plugin(name)
    if entry is None:  # the name was listed but its plugin is gone (uninstalled meanwhile)
        raise UnknownEstimator(f"unknown estimator {name!r}; known: {', '.join(names)}")
    try:
        cls = resolve(entry.target)
    except ImportError as exc:
        raise BadPlugin(f"{entry.label()}: its module does not import: {type(exc).__name__}: {exc}") from None
    except AttributeError as exc:
        raise BadPlugin(f"{entry.label()}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - any error while importing a third party's module
        raise BadPlugin(f"{entry.label()}: importing it raised {type(exc).__name__}: {exc}") from None
    problems = contract_problems(cls)
    if problems:
        raise BadPlugin(f"{entry.label()} is not an estimator: {'; '.join(problems)}")
    return cls


def resolve(target: str):
    """Import ``"module:Class"``."""
    module_name, _, attribute = target.partition(":")
    module = importlib.import_module(module_name)
    obj = module
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise AttributeError(f"{module_name} has no attribute {attribute!r}")
        obj = getattr(obj, part)
    return obj
