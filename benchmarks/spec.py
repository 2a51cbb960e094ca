"""``RunSpec``: one ``bench run``, as a typed dataclass the CLI flags map onto one to one."""
from __future__ import annotations

import ast
import dataclasses
from dataclasses import dataclass, field

from simulation.errors import ConfigError

from .data import FEATURE_GROUPS, TARGETS

PROFILES = ("quick", "paper")


@dataclass(frozen=True)
class RunSpec:
    """What to train and how; every field is a ``bench run`` flag and a suite key."""

    estimator: str  # registry name (``bench list``)
    window: int = 30  # samples a window (30 at 30 Hz: about one second)
    width: int = 128  # units a layer, for the networks
    features: str = "all"  # all, state or forces
    targets: str = "both"  # both (one shared model), slope or compliance
    trials: int = 3  # models trained with seeds seed, seed+1, ...
    seed: int = 0  # the first trial's seed
    epochs: int | None = None  # at most this many epochs (default: 40 on paper, a few on quick)
    patience: int | None = None  # early-stopping patience in epochs (default: 10 on paper)
    params: dict = field(default_factory=dict)  # any other hyperparameter, by name
    profile: str = "paper"  # dataset and training budget: quick or paper
    data: str | None = None  # a dataset folder (default: the profile's, generated or cached)
    threads: int | None = None  # torch threads (default: all cores)
    out: str | None = None  # the run folder (default: in the cache)

    def validate(self) -> "RunSpec":
        for name in ("window", "width", "trials"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"{name} must be a whole number >= 1, got {value!r}")
        for name in ("epochs", "patience", "threads"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or value < 1):
                raise ConfigError(f"{name} must be a whole number >= 1, got {value!r}")
        if self.features not in FEATURE_GROUPS:
            raise ConfigError(f"unknown feature group {self.features!r}; known: {', '.join(FEATURE_GROUPS)}")
        if self.targets not in TARGETS:
            raise ConfigError(f"unknown targets {self.targets!r}; known: {', '.join(TARGETS)}")
        if self.profile not in PROFILES:
            raise ConfigError(f"unknown profile {self.profile!r}; known: {', '.join(PROFILES)}")
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> "RunSpec":
        return dataclasses.replace(self, **changes)


def parse_param(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE read as a Python literal where it is one (1e-3, 5, True, 'x')."""
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise ConfigError(f"--param takes KEY=VALUE, got {text!r}")
    try:
        value = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        value = raw
    return key.strip(), value
