"""Suites: TOML files whose keys are ``bench run``'s flags. A list expands to a grid; named cells
(``[cells.NAME]`` tables) override keys of the top level. Every cell is one ``bench run``.

    estimator = "lstm"          # any RunSpec field: window, width, features, targets, trials,
    trials = 3                  # seed, epochs, patience, and param.KEY for hyperparameters
    [cells.shared]
    [cells.windows]
    window = [15, 7, 3]         # three cells: windows[window=15], ...
    epochs = 20
    [shifts.steep]              # every finished cell also tested on other walks or sensors
    slope_max = 8.0             # (walkbench.harness.shift)
    [stretches]                 # every finished cell's σ over contiguous stretches of its test
    length = 2000               # walks (walkbench.harness.stretches)
    [datasets.adapted]          # cells may train on other datasets (walkbench.harness.loop_spec),
    controller = "oracle"       # among them a DAgger round's: walked_by = "CELL"
"""

from __future__ import annotations

import dataclasses
import itertools
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from walkbench.simulation.errors import ConfigError

from .closed_loop import Ground, LoopPlan
from .loop_spec import TrainingData, check_loop_seed, parse_datasets, parse_grounds, parse_loop
from .shift import Shift, parse_shifts
from .spec import RunSpec, suite_flags
from .stretches import StretchPlan, parse_stretches

SUITES_DIR = Path(__file__).parent.parent / "suites"  # walkbench/suites (benchmarks/suites in a checkout)
#: Suite keys and the types they take: RunSpec's fields marked ``suite`` (not those the suite command sets).
KEYS: dict[str, type] = {f.key: f.type for f in suite_flags()}
NAME_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")
#: ``bench suite``'s flags a suite file may set at its top level (the command line wins).
SETTINGS = ("profile", "jobs")
#: The top level's tables besides ``cells``: each finished cell is also tested on each shift and
#: walked on each ground (``loop_spec``), and its σ taken over contiguous stretches (``stretches``).
TABLES = ("shifts", "grounds", "loop", "datasets", "stretches")
MAX_CELLS = 1000  # the compare suite has 24; a grid of thousands is a typo more often than a plan


@dataclass(frozen=True)
class Cell:
    """One cell of a suite: its name and the run it stands for."""

    name: str
    spec: RunSpec
    dataset: str = ""  # a ``[datasets.NAME]`` it trains on ("": the suite's own dataset)


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    path: Path
    cells: tuple[Cell, ...]
    #: The ``[shifts.NAME]`` tables: each finished cell is also tested on each (``harness.shift``).
    shifts: tuple[Shift, ...] = ()
    #: ``profile`` and ``jobs`` where the file sets them (``SETTINGS``).
    settings: dict = dataclasses.field(default_factory=dict)
    #: The closed loop's ``[grounds.NAME]``, ``[loop]`` and ``[datasets.NAME]`` (``loop_spec``).
    grounds: tuple[Ground, ...] = ()
    loop: LoopPlan = dataclasses.field(default_factory=LoopPlan)
    datasets: dict[str, TrainingData] = dataclasses.field(default_factory=dict)
    #: ``[stretches]``: σ over contiguous stretches of the joined test walks (None: not asked for).
    stretches: StretchPlan | None = None


def known_suites() -> list[str]:
    return sorted(p.stem for p in SUITES_DIR.glob("*.toml"))


def resolve(name_or_file: str) -> Path:
    """A shipped suite by name, or a suite file by path."""
    path = Path(name_or_file)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ConfigError(f"suite file {path} does not exist")
        return path
    shipped = SUITES_DIR / f"{name_or_file}.toml"
    if not shipped.is_file():
        raise ConfigError(f"unknown suite {name_or_file!r}; known: {', '.join(known_suites())} (or a .toml file)")
    return shipped


def _check_value(path: Path, where: str, key: str, value: object) -> list:
    """A key's value, or list of values, of the key's declared type (a grid may not be empty)."""
    expected = KEYS[key]
    values = value if isinstance(value, list) else [value]
    if not values:
        raise ConfigError(f"{path}: {where}{key}: an empty list expands to no cell")
    for v in values:
        if expected is int and (isinstance(v, bool) or not isinstance(v, int)):
            raise ConfigError(f"{path}: {where}{key} = {v!r}: expected a whole number")
        if expected is str and not isinstance(v, str):
            raise ConfigError(f"{path}: {where}{key} = {v!r}: expected a string")
    return values


def _check_table(path: Path, table: dict, where: str) -> dict:
    """Validate one table's keys; return {key: [values]} with ``param.KEY`` entries flattened."""
    out = {}
    for key, value in table.items():
        if key == "param":
            if not isinstance(value, dict):
                raise ConfigError(f"{path}: {where}param must be a table of hyperparameters (param.KEY = VALUE)")
            for pkey, pvalue in value.items():
                if pvalue == []:
                    raise ConfigError(f"{path}: {where}param.{pkey}: an empty list expands to no cell")
                out[f"param.{pkey}"] = pvalue if isinstance(pvalue, list) else [pvalue]
            continue
        if key in ("name", "description", "cells", *TABLES, *SETTINGS) and not where:
            continue
        if key not in KEYS:
            raise ConfigError(f"{path}: {where}unknown key {key!r}; expected one of {', '.join([*KEYS, 'param.KEY'])}")
        out[key] = _check_value(path, where, key, value)
    return out


def _expand(base: dict, name: str, path: Path | None = None) -> list[tuple[str, dict]]:
    varying = [k for k, v in base.items() if len(v) > 1]
    size = 1
    for values in base.values():
        size *= len(values)
    if size > MAX_CELLS:  # counted before any cell is made: a grid of 10^8 would fill the memory first
        raise ConfigError(
            f"{path or name}: the grid expands to {size} cells, more than {MAX_CELLS} (a typo in "
            f"a list? split the suite if you mean it)"
        )
    cells = []
    for combo in itertools.product(*base.values()):
        values = dict(zip(base.keys(), combo))
        suffix = ",".join(f"{k}={values[k]}" for k in varying)
        cells.append((f"{name}[{suffix}]" if suffix else name, values))
    return cells


def _to_spec(path: Path, name: str, values: dict) -> RunSpec:
    if "estimator" not in values:
        raise ConfigError(f"{path}: cell {name!r} names no estimator")
    params = {k[len("param.") :]: v for k, v in values.items() if k.startswith("param.")}
    fields = {k: v for k, v in values.items() if not k.startswith("param.")}
    try:
        return RunSpec.from_dict({**fields, "params": params}).validate()
    except ConfigError as exc:
        raise ConfigError(f"{path}: cell {name!r}: {exc}") from None


def load(name_or_file: str) -> Suite:
    """Read, validate and expand a suite into its cells."""
    path = resolve(name_or_file)
    try:
        document = tomllib.loads(path.read_text())
    except RecursionError:
        raise ConfigError(f"{path}: not a suite (nested too deeply to read)") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    base = _check_table(path, document, "")
    cells_table = document.get("cells", {})
    if not isinstance(cells_table, dict):
        raise ConfigError(f"{path}: cells must be tables: [cells.NAME]")
    datasets = parse_datasets(path, document.get("datasets", {}))
    expanded = []  # (name, values, dataset)
    if cells_table:
        for cell_name, overrides in cells_table.items():
            if not isinstance(overrides, dict):
                raise ConfigError(f"{path}: cells.{cell_name} must be a table")
            overrides = dict(overrides)
            dataset = _dataset_key(path, cell_name, overrides.pop("dataset", ""), datasets)
            merged = {**base, **_check_table(path, overrides, f"cells.{cell_name}.")}
            expanded += [(*cell, dataset) for cell in _expand(merged, cell_name, path)]
    else:
        expanded = [(*cell, "") for cell in _expand(base, document.get("name", path.stem), path)]
    if len(expanded) > MAX_CELLS:
        raise ConfigError(
            f"{path}: the grid expands to {len(expanded)} cells, more than {MAX_CELLS} (a typo in "
            f"a list? split the suite if you mean it)"
        )
    cells = tuple(Cell(name, _to_spec(path, name, values), dataset) for name, values, dataset in expanded)
    names = [c.name for c in cells]
    if len(set(names)) != len(names):
        raise ConfigError(f"{path}: two cells share a name")
    _check_walkers(path, cells, datasets)
    loop = parse_loop(path, document.get("loop", {}))
    check_loop_seed(path, loop, datasets)
    return Suite(
        name=check_name(path, document.get("name", path.stem)),
        description=str(document.get("description", "")),
        path=path,
        cells=cells,
        shifts=parse_shifts(path, document.get("shifts", {})),
        settings=_settings(path, document),
        grounds=parse_grounds(path, document.get("grounds", {})),
        loop=loop,
        datasets=datasets,
        stretches=parse_stretches(path, document.get("stretches")),
    )


def _dataset_key(path: Path, cell: str, name: object, datasets: dict[str, TrainingData]) -> str:
    """A cell's ``dataset`` key: "" (the suite's dataset) or the name of one of its ``[datasets.NAME]``."""
    if name == "" or name in datasets:
        return str(name)
    known = ", ".join(datasets) or "none: add a [datasets.NAME] table"
    raise ConfigError(
        f"{path}: cells.{cell}.dataset = {str(name)[:40]!r}: expected one of the suite's datasets ({known})"
    )


def _check_walkers(path: Path, cells: tuple[Cell, ...], datasets: dict[str, TrainingData]) -> None:
    """Each DAgger round (``walked_by``) names a cell of the suite that trains on a dataset of no round."""
    by_name = {cell.name: cell for cell in cells}
    for training in datasets.values():
        if not training.walked_by:
            continue
        walker = by_name.get(training.walked_by)
        where = f"{path}: datasets.{training.name}.walked_by = {training.walked_by[:60]!r}"
        if walker is None:
            near = [n for n in by_name if n.startswith(training.walked_by.split("[")[0])][:4]
            raise ConfigError(f"{where}: no such cell{' (' + ', '.join(near) + '?)' if near else ''}")
        if walker.dataset and datasets[walker.dataset].walked_by:
            raise ConfigError(f"{where}: that cell trains on a DAgger round itself; one round walks by a first model")
    # The closed-loop table tells a round's cells apart by their estimator and hyperparameters alone.
    trained: dict[tuple, str] = {}
    for cell in (c for c in cells if c.dataset and datasets[c.dataset].walked_by):
        same = (cell.spec.estimator, tuple(sorted((k, repr(v)) for k, v in cell.spec.params.items())))
        if same in trained:
            raise ConfigError(
                f"{path}: cells {trained[same]} and {cell.name} both train {cell.spec.estimator} on a DAgger round; "
                "the closed loop could not tell them apart"
            )
        trained[same] = cell.name


def _settings(path: Path, document: dict) -> dict:
    """The top level's ``profile`` and ``jobs``, checked."""
    from walkbench.simulation.dataset import MAX_JOBS
    from walkbench.simulation.vocabulary import PROFILES

    settings = {key: document[key] for key in SETTINGS if key in document}
    if "profile" in settings and settings["profile"] not in PROFILES:
        raise ConfigError(f"{path}: profile = {settings['profile']!r}: expected one of {', '.join(PROFILES)}")
    jobs = settings.get("jobs")
    if "jobs" in settings and (isinstance(jobs, bool) or not isinstance(jobs, int) or not 1 <= jobs <= MAX_JOBS):
        raise ConfigError(f"{path}: jobs = {jobs!r}: expected a whole number in [1, {MAX_JOBS}]")
    return settings


def check_name(path: Path, name) -> str:
    """A suite's name, which names its folder in the cache: letters, digits, ``_``, ``.``, ``-`` only."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name) or ".." in name or len(name) > 100:
        raise ConfigError(
            f"{path}: suite name {str(name)[:40]!r}{'...' if len(str(name)) > 40 else ''} must be "
            f"1 to 100 letters, digits, '_', '.' or '-' (it names a folder), with no '..'"
        )
    return name


def cell_spec(cell: Cell, **changes) -> RunSpec:
    return dataclasses.replace(cell.spec, **changes)
