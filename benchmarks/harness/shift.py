"""Shifts: test walks that are not what the estimator was trained on, for the robustness suite.

A suite's ``[shifts.NAME]`` tables declare them; each is one of two kinds, or both at once:

- **terrain**: new test walks on other ground, ``slope_max`` (deg; slopes drawn in [-m, m] as for the
  training walks) and/or ``stiffness`` (``[lo, hi]`` N/m). The walks are a dataset of their own,
  made with the suite's profile (same walk length and sampling) and cached like any other: as many
  test walks as the profile's own test split, plus one walk each for the train and validation
  splits a dataset must have (they are never read), from ``TERRAIN_SEED`` so that none repeats a
  training walk.
- **sensor**: the same test windows as the in-distribution test, with the sensors changed at test
  time: ``noise`` (a fraction of each feature's training sigma: Gaussian noise of that sigma added
  to the z-scored features of ``group``, ``state``, ``forces`` or ``all``; a feature constant in
  training, z-scored with a sigma of 1, gets noise of that size in its own unit), and/or ``dead``
  (``"r"`` or ``"l"``: that foot's force features read zero newtons).

Terrain walks come from the suite's profile even when the suite trains on a dataset of its own
(``--data``).

The model reads the shifted features z-scored with its own training statistics, as ``bench eval``
does. Noise is drawn from ``seed`` (default 0) and the shift's name, so a shift is the same on every
run and for every estimator.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from walkbench.estimators.augment import fault_values
from walkbench.estimators.windows import WindowSet
from walkbench.simulation.dataset import (
    MAX_SEGMENT,
    MAX_STIFFNESS,
    MIN_SEGMENT,
    generate,
    make_config,
    split_sizes,
    validate_config,
)
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.vocabulary import FEATURE_GROUPS

#: The dataset seed of terrain-shift walks (the profiles' own datasets use seed 0).
TERRAIN_SEED = 7_000
#: The feet a dead force sensor may belong to.
FEET = ("r", "l")
#: Largest noise, in training sigmas: beyond it the features are noise alone.
MAX_NOISE = 10.0
#: The keys a ``[shifts.NAME]`` table takes.
KEYS = ("slope_max", "stiffness", "noise", "group", "dead", "seed")


@dataclass(frozen=True)
class Shift:
    """One shifted test (see the module's docstring); ``name`` labels it in the results."""

    name: str
    slope_max: float | None = None
    stiffness: tuple[float, float] | None = None
    noise: float = 0.0
    group: str = "all"
    dead: str | None = None
    seed: int = 0

    @property
    def terrain(self) -> bool:
        """Whether it tests on walks of its own (else on the in-distribution test walks)."""
        return self.slope_max is not None or self.stiffness is not None

    @property
    def sensors(self) -> bool:
        return self.noise > 0 or self.dead is not None

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "stiffness": None if self.stiffness is None else list(self.stiffness)}

    def key(self, data_hash: str) -> str:
        """The cache key of this shift's test of a model: its spec, the data it tests on and the code
        that shifts and tests (the model itself is its cell's: a new model is a new cell folder)."""
        text = json.dumps({"shift": self.to_dict(), "data": data_hash, "code": shift_code()}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def describe(self) -> str:
        """A few words for tables and captions: ``slopes ±8°``, ``state noise 2 %``, ``dead r force``."""
        parts = []
        if self.slope_max is not None:
            parts.append(f"slopes ±{self.slope_max:g}°")
        if self.stiffness is not None:
            parts.append(f"stiffness {self.stiffness[0]:g}–{self.stiffness[1]:g} N/m")
        if self.noise:
            parts.append(f"{self.group} noise {100 * self.noise:g} %")
        if self.dead is not None:
            parts.append(f"dead {'right' if self.dead == 'r' else 'left'} force sensor")
        return ", ".join(parts)


def shift_code() -> str:
    """A digest of the code that shifts test windows and tests models on them."""
    digest = hashlib.sha256()
    for name in ("shift.py", "shift_runner.py"):
        digest.update((Path(__file__).parent / name).read_bytes())
    return digest.hexdigest()[:12]


def parse_shifts(path: Path, table: Any) -> tuple[Shift, ...]:
    """The ``[shifts.NAME]`` tables of a suite file, validated (``ConfigError`` naming the file)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: shifts must be tables: [shifts.NAME]")
    return tuple(_parse_one(path, name, values) for name, values in table.items())


def _parse_one(path: Path, name: str, values: Any) -> Shift:
    where = f"{path}: shifts.{name}"
    if not isinstance(values, dict):
        raise ConfigError(f"{where} must be a table")
    unknown = sorted(set(values) - set(KEYS))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; expected one of {', '.join(KEYS)}")
    shift = Shift(name=name, **{k: table_value(where, k, v) for k, v in values.items()})
    if not (shift.terrain or shift.sensors):
        raise ConfigError(f"{where} changes nothing: give slope_max, stiffness, noise or dead")
    return shift


def _number(where: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{where}.{key} = {v!r}: expected a number")
    return float(v)


def _terrain_value(where: str, key: str, value: Any) -> Any:
    """``slope_max`` (deg), ``stiffness`` ([lo, hi] N/m) or ``segment_length`` (m), checked."""
    if key == "slope_max":
        m = _number(where, key, value)
        if not 0 <= m < 45:
            raise ConfigError(f"{where}.slope_max = {value!r}: expected degrees in [0, 45)")
        return m
    if key == "segment_length":
        length = _number(where, key, value)
        if not MIN_SEGMENT <= length <= MAX_SEGMENT:
            raise ConfigError(
                f"{where}.segment_length = {value!r}: expected metres in [{MIN_SEGMENT:g}, {MAX_SEGMENT:g}]"
            )
        return length
    if not (isinstance(value, list) and len(value) == 2):
        raise ConfigError(f"{where}.stiffness = {value!r}: expected [lo, hi] in N/m")
    lo, hi = _number(where, key, value[0]), _number(where, key, value[1])
    if not 0 < lo <= hi <= MAX_STIFFNESS:
        raise ConfigError(f"{where}.stiffness = {value!r}: expected 0 < lo <= hi <= {MAX_STIFFNESS:g} (N/m)")
    return (lo, hi)


def table_value(where: str, key: str, value: Any) -> Any:
    """One key of a ``[shifts.NAME]`` table (and ``slope_max``, ``stiffness``, ``segment_length`` of any
    terrain table), checked."""
    if key in ("slope_max", "stiffness", "segment_length"):
        return _terrain_value(where, key, value)
    if key == "noise":
        noise = _number(where, key, value)
        if not 0 <= noise <= MAX_NOISE:
            raise ConfigError(
                f"{where}.noise = {value!r}: expected a fraction of each feature's sigma in [0, {MAX_NOISE:g}]"
            )
        return noise
    if key == "group":
        if value not in FEATURE_GROUPS:
            raise ConfigError(f"{where}.group = {value!r}: expected one of {', '.join(FEATURE_GROUPS)}")
        return value
    if key == "dead":
        if value not in FEET:
            raise ConfigError(f"{where}.dead = {value!r}: expected one of {', '.join(FEET)} (the foot)")
        return value
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**32:
        raise ConfigError(f"{where}.seed = {value!r}: expected a whole number in [0, 2**32)")
    return value


def terrain_config(shift: Shift, profile: str):
    """The dataset config of a terrain shift's walks (see the module's docstring), validated."""
    base = make_config(profile, slope_max=shift.slope_max, stiffness=shift.stiffness, seed=TERRAIN_SEED)
    test_walks = split_sizes(make_config(profile))["test"]
    episodes = test_walks + 2
    config = dataclasses.replace(
        base, episodes=episodes, split_fractions=(1 / episodes, 1 / episodes, test_walks / episodes)
    )
    validate_config(config)
    sizes = split_sizes(config)
    if sizes != {"train": 1, "val": 1, "test": test_walks}:  # pragma: no cover - the rounding above
        raise ConfigError(f"a terrain shift's walks split as {sizes}, not one train, one val and {test_walks} test")
    return config


def terrain_dataset(shift: Shift, profile: str, *, jobs: int = 1, progress: bool = False) -> Path:
    """The folder of a terrain shift's walks, made or reused from the cache."""
    return generate(terrain_config(shift, profile), jobs=jobs, progress=progress)


def apply_sensors(test: WindowSet, shift: Shift) -> WindowSet:
    """The test windows ``test`` with ``shift``'s sensor changes: the same windows of new features."""
    if not shift.sensors:
        return test
    features = np.array(test.features, dtype=np.float32, copy=True)
    schema = test.schema
    if shift.noise:
        columns = [i for i, f in enumerate(schema) if shift.group == "all" or f["group"] == shift.group]
        if not columns:
            raise ConfigError(f"shift {shift.name}: the model reads no {shift.group} feature to add noise to")
        rng = np.random.default_rng([shift.seed, *shift.name.encode()])
        features[:, columns] += rng.normal(0.0, shift.noise, size=(len(features), len(columns))).astype(np.float32)
    if shift.dead is not None:
        columns = [
            i for i, f in enumerate(schema) if f["group"] == "forces" and f["name"].startswith(f"{shift.dead}_foot")
        ]
        if not columns:
            raise ConfigError(f"shift {shift.name}: the model reads no force feature of the {shift.dead} foot")
        dead, _ = fault_values(test)  # zero newtons, z-scored: what augmentation's dead sensors read
        features[:, columns] = dead[columns]
    return dataclasses.replace(test, features=features)
