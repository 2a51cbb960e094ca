"""A suite file's closed-loop tables, validated (``ConfigError`` naming the file and key).

- ``[grounds.NAME]``: a terrain cell the walker walks in the loop (``slope_max`` degrees,
  ``stiffness`` [lo, hi] N/m; the default ground's where not given): ``closed_loop.Ground``.
- ``[loop]``: how each ground is walked, ``walks``, ``seconds``, ``seed``, ``delay``
  (``closed_loop.LoopPlan``); the ``quick`` profile walks at most ``QUICK_WALKS`` walks of at most
  ``QUICK_SECONDS`` s, as its datasets are smaller. Its seed is no training dataset's
  (``check_loop_seed``): the loop is walked on ground no training walk saw.
- ``[datasets.NAME]``: a training dataset of the profile's size (or ``episodes`` walks of
  ``seconds`` s) walked by another gait or ground (``controller``, ``slope_max``, ``stiffness``,
  ``segment_length`` m); a cell trains on it with
  ``dataset = "NAME"``, and NAME is that cell's ``training`` in the closed-loop table (the suite's own
  dataset is ``BLIND_GAIT``).
- ``[datasets.NAME]`` with ``walked_by = "CELL"``: one round of DAgger. The finished cell's model
  walks as many walks as its own training data holds, of the same length on the same ground, by
  its own estimate (``model_gait.ModelGait``, as late as ``[loop]``'s delay; on ``seed``, default
  ``DAGGER_SEED``, new ground: not 0, the profiles' seed), labelled by the truth, and they join that
  training data's train split (``walkbench.simulation.aggregate``); its cells' ``training`` is
  ``DAGGER``, so no two of them may train the same estimator with the same hyperparameters. Made
  after the cells of the other datasets finish.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from walkbench.simulation.config import DatasetConfig, TerrainConfig
from walkbench.simulation.dataset import MAX_SECONDS, MAX_SEED, MIN_SECONDS, is_number, is_whole, make_config
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.vocabulary import DATASET_CONTROLLERS

from .beliefs import MAX_DELAY_S
from .closed_loop import Ground, LoopPlan
from .shift import table_value

#: The keys of a ``[datasets.NAME]`` table that shape its ground.
TERRAIN_KEYS = ("slope_max", "stiffness", "segment_length")
#: The keys of a ``[datasets.NAME]`` table that size it (the profile's size where not given).
SIZE_KEYS = ("episodes", "seconds")
#: The training name of the cells that train on the suite's own dataset (the blind gait's walks).
BLIND_GAIT = "blind_gait"
#: The training name of the cells that train on a DAgger round's data (a ``walked_by`` dataset).
DAGGER = "dagger"
#: The seed of a DAgger round's walks unless its table sets one: ground no profile's dataset walks.
DAGGER_SEED = 1
#: The gaits a ``[datasets.NAME]`` table names as its ``controller`` (a model's: ``walked_by``).
TABLE_CONTROLLERS = tuple(c for c in DATASET_CONTROLLERS if c != "estimated")
QUICK_WALKS = 4
QUICK_SECONDS = 15.0
MAX_WALKS = 10_000
DEFAULT_SLOPE, DEFAULT_STIFFNESS = TerrainConfig().slope_max, TerrainConfig().stiffness


@dataclass(frozen=True)
class TrainingData:
    """A ``[datasets.NAME]`` table: the profile's dataset, walked by ``controller`` on this ground."""

    name: str
    controller: str = "blind"
    slope_max: float | None = None
    stiffness: tuple[float, float] | None = None
    segment_length: float | None = None
    walked_by: str = ""  # a DAgger round: the cell whose model walks it (see the module's docstring)
    seed: int = DAGGER_SEED  # a DAgger round's walks' seed
    episodes: int | None = None  # walks (None: the profile's)
    seconds: float | None = None  # s a walk (None: the profile's)

    @property
    def training(self) -> str:
        """What the closed-loop table calls the training of the cells that train on it."""
        return DAGGER if self.walked_by else self.name

    def config(self, profile: str):
        """The dataset config on ``profile``'s size (validated); not for a DAgger round, whose
        ground is its walker's training data's (``dagger_config``)."""
        if self.walked_by:
            raise ConfigError(f"datasets.{self.name} is walked by cell {self.walked_by}: its ground is that cell's")
        return make_config(
            profile,
            episodes=self.episodes,
            seconds=self.seconds,
            slope_max=self.slope_max,
            stiffness=self.stiffness,
            controller=self.controller,
            segment_length=self.segment_length,
        )


def _tables(path: Path, table: Any, kind: str) -> dict[str, dict]:
    if not isinstance(table, dict) or not all(isinstance(v, dict) for v in table.values()):
        raise ConfigError(f"{path}: {kind} must be tables: [{kind}.NAME]")
    return table


def _known(where: str, values: dict, keys: tuple[str, ...]) -> None:
    unknown = sorted(set(values) - set(keys))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; expected one of {', '.join(keys)}")


def parse_grounds(path: Path, table: Any) -> tuple[Ground, ...]:
    grounds = []
    for name, values in _tables(path, table, "grounds").items():
        where = f"{path}: grounds.{name}"
        _known(where, values, ("slope_max", "stiffness"))
        slope = table_value(where, "slope_max", values["slope_max"]) if "slope_max" in values else DEFAULT_SLOPE
        stiffness = table_value(where, "stiffness", values["stiffness"]) if "stiffness" in values else DEFAULT_STIFFNESS
        grounds.append(Ground(name, slope, stiffness))
    return tuple(grounds)


def dagger_config(training: TrainingData, base):
    """The config of a DAgger round's walks: its walker's training data's (``base``, a
    ``DatasetConfig``), walked by the estimated gait on the round's seed."""
    return dataclasses.replace(base, controller="estimated", seed=training.seed)


def parse_datasets(path: Path, table: Any) -> dict[str, TrainingData]:
    datasets = {}
    for name, values in _tables(path, table, "datasets").items():
        where = f"{path}: datasets.{name}"
        _known(where, values, ("controller", *TERRAIN_KEYS, *SIZE_KEYS, "walked_by", "seed"))
        if name in (BLIND_GAIT, DAGGER):
            raise ConfigError(f"{where}: {name} names the training of other cells; call this one otherwise")
        datasets[name] = _dagger_round(where, name, values) if "walked_by" in values else _training(where, name, values)
    return datasets


def _training(where: str, name: str, values: dict) -> TrainingData:
    if "seed" in values:
        raise ConfigError(f"{where}.seed: a training dataset walks the profile's seed; seed goes with walked_by")
    controller = values.get("controller", "blind")
    if controller not in TABLE_CONTROLLERS:
        raise ConfigError(
            f"{where}.controller = {controller!r}: expected one of {', '.join(TABLE_CONTROLLERS)} "
            "(a model's gait: walked_by = CELL)"
        )
    terrain = {k: table_value(where, k, values[k]) for k in TERRAIN_KEYS if k in values}
    episodes, seconds = values.get("episodes"), values.get("seconds")
    if episodes is not None and not is_whole(episodes):
        raise ConfigError(f"{where}.episodes = {episodes!r:.40}: expected a whole number of walks")
    if seconds is not None and not is_number(seconds):
        raise ConfigError(f"{where}.seconds = {seconds!r:.40}: expected seconds a walk")
    return TrainingData(name, controller, **terrain, episodes=episodes, seconds=seconds)


def _dagger_round(where: str, name: str, values: dict) -> TrainingData:
    walker, seed = values["walked_by"], values.get("seed", DAGGER_SEED)
    if not isinstance(walker, str) or not walker:
        raise ConfigError(f"{where}.walked_by = {walker!r:.40}: expected the name of one of the suite's cells")
    shaped = sorted(set(values) & {"controller", *TERRAIN_KEYS, *SIZE_KEYS})
    if shaped:
        raise ConfigError(
            f"{where}.{shaped[0]}: a dataset walked_by a cell walks that cell's ground by its gait, as many walks"
        )
    if not is_whole(seed) or not 1 <= seed <= MAX_SEED:
        raise ConfigError(f"{where}.seed = {seed!r}: expected a whole number in [1, 2**32) (0 is the profiles' ground)")
    return TrainingData(name, "estimated", walked_by=walker, seed=int(seed))


def parse_loop(path: Path, table: Any) -> LoopPlan:
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: loop must be a table: [loop]")
    where = f"{path}: loop"
    _known(where, table, ("walks", "seconds", "seed", "delay"))
    values = {**dataclasses.asdict(LoopPlan()), **table}
    walks, seconds, seed, delay = values["walks"], values["seconds"], values["seed"], values["delay"]
    if not is_whole(walks) or not 1 <= walks <= MAX_WALKS:
        raise ConfigError(f"{where}.walks = {walks!r}: expected a whole number in [1, {MAX_WALKS}]")
    if not is_number(seconds) or not MIN_SECONDS <= seconds <= MAX_SECONDS:
        raise ConfigError(f"{where}.seconds = {seconds!r}: expected seconds in [{MIN_SECONDS}, {MAX_SECONDS:g}]")
    if not is_whole(seed) or not 0 <= seed <= MAX_SEED:
        raise ConfigError(f"{where}.seed = {seed!r}: expected a whole number in [0, 2**32)")
    if not is_number(delay) or not 0 <= delay <= MAX_DELAY_S:
        raise ConfigError(f"{where}.delay = {delay!r}: expected seconds in [0, {MAX_DELAY_S:g}]")
    return LoopPlan(walks=walks, seconds=float(seconds), seed=seed, delay=float(delay))


def check_loop_seed(path: Path, plan: LoopPlan, datasets: dict[str, TrainingData]) -> None:
    """The loop walks ground no training walk was on: its seed is neither the profiles' datasets'
    (``DatasetConfig``'s) nor a DAgger round's (a walk's ground is drawn from its seed and index
    alone, so another seed is other ground)."""
    trained = {"the profiles' datasets walk": DatasetConfig().seed}
    trained.update({f"datasets.{t.name} walks": t.seed for t in datasets.values() if t.walked_by})
    for source, seed in trained.items():
        if plan.seed == seed:
            raise ConfigError(
                f"{path}: loop.seed = {plan.seed}: {source} that seed; the loop must walk ground no "
                "training walk was on (another seed)"
            )


def plan_for(plan: LoopPlan, profile: str) -> LoopPlan:
    """The plan a profile walks: ``quick`` at most ``QUICK_WALKS`` walks of ``QUICK_SECONDS`` s."""
    if profile != "quick":
        return plan
    return dataclasses.replace(plan, walks=min(plan.walks, QUICK_WALKS), seconds=min(plan.seconds, QUICK_SECONDS))
