"""From a ``RunSpec`` to an estimator class and the hyperparameters its trials get.

The run flags ``width``, ``epochs``, ``patience``, ``threads`` and ``device`` are ordinary hyperparameters: each
sets the estimator's parameter of the same name where the estimator declares one (``param_names``).
A ``width``, ``epochs`` or ``patience`` flag that the estimator has no parameter for (or lists in
``ignores``, as a plugin may) is recorded as not applicable; ``width`` always is then, since it always
has a value; ``epochs`` and ``patience`` only when given. ``threads`` and ``device`` are run
settings, not results: where no parameter takes one, it is simply not passed (never recorded as not
applicable).
``window`` and ``features`` are the harness's own (they shape the data) and are recorded as not
applicable only when the estimator lists them in ``ignores``.
"""

from __future__ import annotations

from typing import Any

from walkbench.estimators import registry
from walkbench.estimators.base import BaseEstimator
from walkbench.simulation.errors import ConfigError

from .spec import RunSpec

#: Run flags that set the estimator parameter of the same name; recorded as not applicable otherwise.
PARAMETER_FLAGS = ("width", "epochs", "patience")
#: Run settings passed to the estimator parameter of the same name where there is one, else dropped.
SETTING_FLAGS = ("threads", "device")
#: Data flags an estimator may declare it does not read (``ignores``).
DATA_FLAGS = ("window", "features")


def resolve_estimator(name: str) -> type[BaseEstimator]:
    """The estimator class registered as ``name`` (``ConfigError`` for an unknown or broken one)."""
    try:
        return registry.load(name)
    except (registry.UnknownEstimator, registry.BadPlugin) as exc:
        raise ConfigError(str(exc)) from None


def estimator_params(cls: type[BaseEstimator], spec: RunSpec) -> tuple[dict[str, Any], list[str]]:
    """The hyperparameters a trial gets, and the spec flags that do not apply to this estimator."""
    names = set(cls.param_names())
    if "seed" in spec.params:
        raise ConfigError(
            "--param seed: the seed is a flag of its own (--seed, or seed in a suite); trials take seed, seed + 1, ..."
        )
    for setting in SETTING_FLAGS:
        if setting in spec.params:
            raise ConfigError(f"--param {setting}: it is a flag of its own (--{setting})")
    unknown = sorted(set(spec.params) - names)
    if unknown:
        raise ConfigError(
            f"unknown --param {', '.join(unknown)} for {spec.estimator}; "
            f"it takes: {', '.join(sorted(names - {'seed'})) or 'none'}"
        )
    params = dict(cls.quick_params()) if spec.profile == "quick" else {}
    not_applicable = []
    for flag in PARAMETER_FLAGS:
        value = getattr(spec, flag)
        if flag in names and flag not in cls.ignores:
            if value is not None:
                params[flag] = value
        elif value is not None:
            not_applicable.append(flag)
    for flag in SETTING_FLAGS:
        value = getattr(spec, flag)
        if flag in names and value is not None:
            params[flag] = value
    not_applicable += [flag for flag in DATA_FLAGS if flag in cls.ignores]
    params.update(spec.params)
    params = {k: v for k, v in params.items() if k in names}
    check_params(cls, {**params, **({"seed": spec.seed + spec.trials - 1} if "seed" in names else {})})
    return params, not_applicable


def check_params(cls: type[BaseEstimator], params: dict[str, Any]) -> None:
    """The estimator's own check of hyperparameter types and ranges, as a ``ConfigError``."""
    try:
        cls.validate_params(params)  # every registered class derives from BaseEstimator
    except ValueError as exc:
        raise ConfigError(f"--param: {exc}") from None
