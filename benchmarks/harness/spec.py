"""``RunSpec``: one ``bench run``, as a typed dataclass the CLI flags map onto one to one."""

from __future__ import annotations

import ast
import dataclasses
from dataclasses import dataclass, field

from simulation.dataset import MAX_SEED, is_whole
from simulation.errors import ConfigError
from simulation.vocabulary import FEATURE_GROUPS, PROFILES, TARGET_SETS

#: Upper bounds: beyond them a typo (an extra zero) would run for days or exhaust memory.
MAX_WINDOW = 10_000  # samples (over 5 minutes at 30 Hz)
MAX_WIDTH = 4096
MAX_TRIALS = 100
MAX_EPOCHS = 100_000
MAX_THREADS = 1024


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

    def validate(self) -> RunSpec:
        """Check every field's type and range (``ConfigError`` naming it); returns ``self``."""
        if not isinstance(self.estimator, str) or not self.estimator:
            raise ConfigError(f"estimator must be a name from `bench list`, got {self.estimator!r}")
        for name, high in (("window", MAX_WINDOW), ("width", MAX_WIDTH), ("trials", MAX_TRIALS)):
            value = getattr(self, name)
            if not is_whole(value) or not 1 <= value <= high:
                raise ConfigError(f"{name} must be a whole number in [1, {high}], got {value!r}")
        for name, high in (("epochs", MAX_EPOCHS), ("patience", MAX_EPOCHS), ("threads", MAX_THREADS)):
            value = getattr(self, name)
            if value is not None and (not is_whole(value) or not 1 <= value <= high):
                raise ConfigError(f"{name} must be a whole number in [1, {high}], got {value!r}")
        if not is_whole(self.seed) or not 0 <= self.seed <= MAX_SEED - (self.trials - 1):
            raise ConfigError(f"seed must be a whole number in [0, 2**32 - trials], got {self.seed!r}")
        if not isinstance(self.params, dict) or not all(isinstance(k, str) for k in self.params):
            raise ConfigError(f"params must map names to values, got {self.params!r}")
        if self.features not in FEATURE_GROUPS:
            raise ConfigError(f"unknown feature group {self.features!r}; known: {', '.join(FEATURE_GROUPS)}")
        if self.targets not in TARGET_SETS:
            raise ConfigError(f"unknown targets {self.targets!r}; known: {', '.join(TARGET_SETS)}")
        if self.profile not in PROFILES:
            raise ConfigError(f"unknown profile {self.profile!r}; known: {', '.join(PROFILES)}")
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> RunSpec:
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
