"""``bench suite``: run every cell of a suite, cached, resumable, in parallel; one long-form results table.

Each cell is cached under a hash of its spec, the dataset's hash and the code version: a rerun
skips finished cells, an interrupted suite resumes where it stopped, ``--force`` reruns. A cell
that fails is recorded with its error and the suite goes on; a skipped combination is recorded
with its reason. Cells from another code version stay in their folders and are listed, never mixed
into the results.
"""

from __future__ import annotations

import hashlib
import json
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from walkbench.simulation import cache, jsonio, outputs
from walkbench.simulation.dataset import connect, is_whole, load_manifest, validate_parallel
from walkbench.simulation.errors import ConfigError, UnusableData
from walkbench.simulation.replace import new_file
from walkbench.simulation.vocabulary import PROFILES, cpu_count

from . import cell_check
from . import suite as suite_module
from .data import profile_dataset
from .loop_runner import LOOP_TABLE, run_loops
from .loop_spec import BLIND_GAIT
from .records import CellRecord, ResultRow, RunResult, result_rows
from .references import REFERENCES, write_references
from .runner import Figures, Skipped, check_window_fits_profile, estimator_params, resolve_estimator, run
from .shift import terrain_config
from .shift_runner import SHIFTS_TABLE, run_shifts
from .spec import RunSpec
from .stretches import STRETCHES_TABLE, run_stretches
from .suite import Suite
from .suite_files import RESULTS
from .versions import code_version, git_commit

CELL_DOC = cell_check.CELL_DOC


def cell_key(spec: RunSpec, dataset_hash: str, version: str, numerics: str | None = None) -> str:
    """The cache key of a cell: its spec, the data and the code, and ``numerics`` where a caller
    computes with other kernels than a plain suite's (``bench regress``: pinned, one thread)."""
    core = {k: v for k, v in spec.to_dict().items() if k not in ("out", "threads", "device", "data")}
    key = {"spec": core, "data": dataset_hash, "code": version, **({"numerics": numerics} if numerics else {})}
    text = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def expected_cost(spec: RunSpec) -> float:
    """A rough relative cost of a cell, only to order the work: trials x window x epochs x width^2 for
    estimators that train in epochs, a small fraction of that for the rest. Run longest first, the
    last cells to start are short ones, so no job runs on alone for long at the end."""
    try:
        epochs_based = resolve_estimator(spec.estimator).trains_in_epochs
    except ConfigError:
        return 0.0
    base = spec.trials * spec.window
    return base * (spec.epochs or 40) * (spec.width / 128) ** 2 if epochs_based else base * 0.1


def validate_suite(suite: Suite, profile: str, data: str | None = None) -> None:
    """Every cell's estimator resolves and its hyperparameters are known, typed and in range, before
    the first cell runs (a skipped combination is not an error: it is recorded with its reason)."""
    for cell in suite.cells:
        spec = cell.spec.replace(profile=profile)
        try:
            spec.validate()
            estimator_params(resolve_estimator(spec.estimator), spec)
            if data is None:
                check_window_fits_profile(spec)
        except ConfigError as exc:
            raise ConfigError(f"{suite.path}: cell {cell.name!r}: {exc}") from None


def failed_cells(folder: Path) -> list[dict]:
    """The cells of a finished suite folder that failed (name and error), from its ``suite.json``."""
    document = json.loads((Path(folder) / "suite.json").read_text())
    return [c for c in document["cells"] if c.get("status") == "failed"]


def run_cell(name: str, spec: RunSpec, folder: str, figures: Figures | None = None) -> CellRecord:
    """Run one cell into ``folder``; never raises: the outcome is in the returned record."""
    cell_folder = Path(folder)
    start = time.perf_counter()
    status, reason, error, trace = "ok", None, None, None
    try:
        run(spec.replace(out=str(cell_folder / "run")), log=lambda *a, **k: None, figures=figures)
    except Skipped as exc:
        status, reason = "skipped", str(exc)
    except Exception as exc:  # noqa: BLE001 - a failed cell is recorded, the suite goes on
        status, error, trace = "failed", f"{type(exc).__name__}: {exc}", traceback.format_exc(limit=6)
    seconds = round(time.perf_counter() - start, 2)
    # The run's files are checked against these before the cell is reused.
    files = cell_check.run_checksums(cell_folder / "run") if status == "ok" else None
    record = CellRecord(name, spec.to_dict(), cell_folder.name, status, reason, error, trace, seconds, files)
    cell_folder.mkdir(parents=True, exist_ok=True)
    jsonio.write(cell_folder / CELL_DOC, record.to_document(), default=str)
    outputs.write_marker(cell_folder, outputs.CELL)  # cell.json; its run folder has a marker of its own
    return record


def run_suite(
    name_or_file: str,
    *,
    profile: str | None = None,
    jobs: int | None = None,
    backend: str = "loky",
    address: str | None = None,
    out: str | Path | None = None,
    force: bool = False,
    progress: bool = False,
    data: str | None = None,
    threads: int | None = None,
    device: str | None = None,
    numerics: str | None = None,
    figures: Figures | None = None,
    log: Callable[..., object] = print,
) -> Path:
    """Run a suite; return its folder (``results.parquet``, ``cells/``, then the report).

    ``threads``: torch threads a cell (default: the cores shared out among the jobs); ``device``:
    where the torch estimators train (``RunSpec.device``; like ``threads``, a setting that is not part
    of a cell's key); ``numerics``: a tag of the kernels the cells compute with, part of their cache
    key (see ``cell_key``)."""
    suite = suite_module.load(name_or_file)
    # The command line's (or caller's) profile and jobs, else the suite file's, else paper on 1 job.
    profile = profile if profile is not None else suite.settings.get("profile", "paper")
    jobs = jobs if jobs is not None else suite.settings.get("jobs", 1)
    folder = Path(out) if out else cache.cache_root() / "suites" / f"{suite.name}-{profile}"
    _check(
        suite, folder, "--out" if out else "the suite folder", profile, jobs, backend, address, data, threads, device
    )
    dataset = Path(data) if data else profile_dataset(profile, progress=progress)
    dataset_hash = load_manifest(dataset)["hash"]
    datasets = _training_datasets(suite, profile, dataset, jobs, progress)
    threads = threads or max(1, cpu_count() // jobs)
    settings = {"profile": profile, "data": str(dataset), "threads": threads, "device": device}
    work = _Cells(folder, settings, numerics, force, figures, (jobs, backend, address, progress), log)
    first = [cell for cell in suite.cells if cell.dataset in datasets]  # a DAgger round's cells come after
    records, todo = work.plan(first, datasets)
    log(
        f"suite {suite.name} ({profile}): {len(suite.cells)} cells, {len(records)} cached, "
        f"{len(todo)} to run on {jobs} job(s) x {threads} thread(s)"
        + (f"; {len(suite.cells) - len(first)} more after a DAgger round" if len(first) < len(suite.cells) else "")
    )
    commit = git_commit()  # the checkout that ran, read before anything can change it
    start = time.perf_counter()
    cells_run = work.run(todo, records)
    if len(first) < len(suite.cells):
        cells_run += _dagger_phase(suite, work, records, datasets)
    wall = round(time.perf_counter() - start, 2)
    this_run = {"jobs": jobs, "threads": threads, "wall_seconds": wall, "cells_run": cells_run, "commit": commit}
    ordered = [records[c.name] for c in suite.cells]
    stale = _write_results(folder, suite, ordered, settings, dataset_hash, this_run)
    _after_cells(folder, suite, ordered, profile, dataset, jobs, progress, log)
    if stale:
        log(f"  {len(stale)} cell folder(s) from other code versions or specs are left out of the results")
    return folder


@dataclass(frozen=True)
class _Cells:
    """How a suite's cells are planned and run: its folder, the settings every cell takes, the
    numerics tag, ``--force``, the figures, the fan-out (jobs, backend, address, progress) and the log."""

    folder: Path
    settings: dict
    numerics: str | None
    force: bool
    figures: Figures | None
    parallel: tuple
    log: Callable[..., object]

    def plan(self, cells, datasets: dict[str, tuple[Path, str]]):
        return _plan_cells(cells, self.folder, self.settings, datasets, self.numerics, self.force, self.figures)

    def run(self, todo: list, records: dict[str, CellRecord]) -> int:
        return _run_cells(todo, records, self.parallel, self.log)


def _dagger_phase(suite, work: _Cells, records: dict[str, CellRecord], datasets: dict) -> int:
    """Each DAgger round's data, made once its walker has finished, then the round's cells (their
    records into ``records``); how many cells ran."""
    rounds, skipped = _dagger_rounds(suite, work, records, datasets)
    later = [cell for cell in suite.cells if cell.dataset in rounds]
    done, todo = work.plan(later, {**datasets, **rounds})
    records.update(done)
    records.update(skipped)
    work.log(f"DAgger round: {len(later)} cell(s), {len(done)} cached, {len(todo)} to run; {len(skipped)} skipped")
    return work.run(todo, records)


def _after_cells(
    folder: Path, suite, ordered: list[CellRecord], profile: str, dataset: Path, jobs: int, progress: bool, log
) -> None:
    """What the finished cells are put through once all have run: the shifts, the stretches, the
    dataset's references and the closed loop."""
    if suite.shifts:
        run_shifts(
            folder, suite.shifts, ordered, profile=profile, dataset=dataset, jobs=jobs, progress=progress, log=log
        )
    if suite.stretches is not None:
        run_stretches(folder, suite.stretches, ordered, log=log)
    write_references(folder, dataset)
    if suite.grounds:
        trainings = {c.name: suite.datasets[c.dataset].training if c.dataset else BLIND_GAIT for c in suite.cells}
        run_loops(folder, suite.grounds, suite.loop, ordered, profile=profile, trainings=trainings, jobs=jobs, log=log)


def _check(
    suite, folder: Path, what: str, profile: str, jobs: int, backend: str, address, data, threads, device
) -> None:
    """Every check a suite makes before the dataset is made or any cell runs; then its folder is started."""
    if profile not in PROFILES:
        raise ConfigError(f"unknown profile {profile!r}; known: {', '.join(PROFILES)}")
    validate_parallel(jobs, backend, address)
    if threads is not None and (not is_whole(threads) or threads < 1):
        raise ConfigError(f"threads must be a whole number >= 1, got {threads!r}")
    if device is not None:
        RunSpec(estimator="-", device=device).validate()  # a known device, and cuda only with a GPU
    # Checked first (the cells' validation below may import torch; a scheduler may take seconds to
    # answer), and before the dataset is made or any cell runs. The marker goes in first so that an
    # interrupted suite's folder (cells only) is still recognised as walkbench's when it resumes.
    outputs.claim(folder, outputs.SUITE, what)  # every file in it walkbench's
    # Terrain shifts and training datasets make walks of their own (a DAgger round's in phase 2).
    if data is None or suite.datasets or any(shift.terrain for shift in suite.shifts):
        outputs.check_location(cache.dataset_cache(), "the dataset cache")
    if any(training.walked_by for training in suite.datasets.values()):
        outputs.check_location(cache.walks_cache(), "the walk cache")
    for name, training in suite.datasets.items():
        if training.walked_by:
            continue  # a DAgger round walks its walker's training data's ground
        try:
            training.config(profile)  # a dataset no walk can be made of is refused now
        except ConfigError as exc:
            raise ConfigError(f"{suite.path}: datasets.{name}: {exc}") from None
    validate_suite(suite, profile, data)
    for shift in suite.shifts:
        if shift.terrain:
            terrain_config(shift, profile)  # ground no walk can be made on is refused now, not after training
    if address is not None:
        connect(address).close()  # a dead scheduler is one line now, not after the dataset is made
    outputs.start(folder, outputs.SUITE, what)


def _training_datasets(suite, profile: str, dataset: Path, jobs: int, progress: bool) -> dict[str, tuple[Path, str]]:
    """Each cell's training data by its ``dataset`` key: "" the suite's ``dataset``, then each
    ``[datasets.NAME]`` made (or reused from the cache) on the profile's size; (folder, hash) each."""
    from walkbench.simulation.dataset import generate

    folders = {"": dataset}
    for name, training in suite.datasets.items():
        if not training.walked_by:  # a DAgger round's data is made once its walker has finished
            folders[name] = generate(training.config(profile), jobs=jobs, progress=progress)
    return {name: (Path(f), str(load_manifest(f)["hash"])) for name, f in folders.items()}


def _dagger_rounds(
    suite, work: _Cells, records: dict[str, CellRecord], datasets: dict
) -> tuple[dict[str, tuple[Path, str]], dict[str, CellRecord]]:
    """Each DAgger round's data (by its dataset name: folder and hash), walked by its walker
    cell's model (its belief as late as the suite's loop walks it) and joined to that cell's
    training data; and the records of the cells skipped because their round's walker did not
    finish or walked nothing to learn from."""
    from walkbench.simulation.aggregate import aggregate
    from walkbench.simulation.config import DatasetConfig, from_dict
    from walkbench.simulation.dataset import generate

    from .loop_spec import dagger_config
    from .model_gait import ModelGait

    jobs, _, _, progress = work.parallel
    cells = {cell.name: cell for cell in suite.cells}
    rounds, skipped = {}, {}
    for name, training in suite.datasets.items():
        if not training.walked_by:
            continue
        walker = records.get(training.walked_by)
        reason = f"its DAgger round's walker, cell {training.walked_by}, did not finish"
        if walker is not None and walker.status == "ok":
            base = datasets[cells[training.walked_by].dataset][0]
            config = dagger_config(training, from_dict(DatasetConfig, load_manifest(base)["config"]))
            work.log(f"DAgger round {name}: {config.episodes} walks by the model of cell {walker.name}")
            gait = ModelGait.of_run(work.folder / "cells" / walker.key / "run", config.sim, delay=suite.loop.delay)
            try:
                joined = aggregate(base, generate(config, jobs=jobs, progress=progress, gait=gait))
                rounds[name] = (joined, str(load_manifest(joined)["hash"]))
                continue
            except UnusableData as exc:  # every walk fell: the round's cells are skipped, with why
                reason = f"its DAgger round's walks hold nothing to learn from: {exc}"
                work.log(f"  DAgger round {name}: {exc}")
        for cell in (c for c in suite.cells if c.dataset == name):
            skipped[cell.name] = _skipped(cell, work, name, reason)
    return rounds, skipped


def _skipped(cell, work: _Cells, round_name: str, reason: str) -> CellRecord:
    """The record of a cell whose DAgger round was not made: never run, keyed like a cell on data
    that does not exist (no folder is written for it)."""
    spec = cell.spec.replace(**{**work.settings, "data": ""})
    key = cell_key(spec, f"no DAgger round {round_name}", code_version(), work.numerics)
    return CellRecord(cell.name, spec.to_dict(), key, "skipped", reason)


def _run_cells(todo: list, records: dict[str, CellRecord], parallel: tuple, log) -> int:
    """Run the cells ``todo`` (``_plan_cells``'s), longest first, into ``records``; how many ran."""
    todo = sorted(todo, key=lambda item: -expected_cost(item[1]))  # the results keep the suite's order
    for record in _execute(todo, *parallel):
        records[record.name] = record
        if record.status == "failed":
            log(f"  cell {record.name} failed: {record.error}")
    return len(todo)


def _plan_cells(
    cells, folder: Path, settings: dict, datasets: dict[str, tuple[Path, str]], numerics, force: bool, figures
) -> tuple[dict[str, CellRecord], list[tuple[str, RunSpec, str, Figures | None]]]:
    """The ``cells`` already finished (by name) and those to run, each as ``run_cell``'s arguments;
    a cell folder to be rerun is emptied of what walkbench wrote there (a file of the user's stops it)."""
    version = code_version()
    todo: list[tuple[str, RunSpec, str, Figures | None]] = []
    records: dict[str, CellRecord] = {}
    for cell in cells:
        data, dataset_hash = datasets[cell.dataset]
        spec = cell.spec.replace(**{**settings, "data": str(data)})
        try:
            cell_version = code_version(resolve_estimator(spec.estimator))
        except ConfigError:
            cell_version = version  # an unknown estimator: the cell will record the error
        cell_folder = folder / "cells" / cell_key(spec, dataset_hash, cell_version, numerics)
        done = None if force else cell_check.finished(cell_folder)
        if done is not None:
            records[cell.name] = done
            continue
        left = outputs.remove(cell_folder)  # what walkbench wrote there; never a file of the user's
        if left:
            raise ConfigError(f"{cell_folder} holds {', '.join(left[:3])}, not written by walkbench; move it away")
        todo.append((cell.name, spec, str(cell_folder), figures))
    return records, todo


def _write_results(
    folder: Path, suite, ordered: list[CellRecord], settings: dict, dataset_hash: str, this_run: dict
) -> list[str]:
    """``suite.json`` and ``results.parquet`` of the cells ``ordered``; returns the stale cell folders
    (other code versions or specs), which the results leave out."""
    stale = _stale_cells(folder, {r.key for r in ordered})
    previous = _previous_run(folder)
    # Nothing ran: keep the figures of the run that made these results.
    last_run = previous if not this_run["cells_run"] and previous else this_run
    suite_doc = {
        "suite": suite.name,
        "file": str(suite.path),
        "profile": settings["profile"],
        "dataset": settings["data"],
        "dataset_hash": dataset_hash,
        "code_version": code_version(),
        **last_run,
        "cell_seconds": round(sum(r.seconds or 0 for r in ordered), 1),
        "stale_cells": stale,
        # Each cell's training data: "" the suite's own dataset, else the [datasets.NAME] it names.
        "cells": [{**r.summary(), "dataset": c.dataset} for r, c in zip(ordered, suite.cells)],
    }
    jsonio.write(folder / "suite.json", suite_doc)
    # An earlier run's shifts, walks, stretches and references never outlive its cells.
    for derived in (SHIFTS_TABLE, LOOP_TABLE, STRETCHES_TABLE, REFERENCES):
        (folder / derived).unlink(missing_ok=True)
    with new_file(folder / RESULTS) as temporary:
        results_table(folder, ordered).to_parquet(temporary, index=False)
    outputs.record(folder, outputs.SUITE, "suite.json", SHIFTS_TABLE, LOOP_TABLE, STRETCHES_TABLE, REFERENCES, RESULTS)
    return stale


def _execute(todo, jobs: int, backend: str, address: str | None, progress: bool):
    """Run the cells ``todo`` (``run_cell``'s arguments each) and yield their records as they finish."""
    import contextlib

    from walkbench.simulation.parallel import fan_out
    from walkbench.simulation.progress import progress_bar

    with (
        progress_bar(len(todo), "cells", "cell", enabled=progress) as bar,
        contextlib.closing(fan_out(run_cell, todo, jobs=jobs, backend=backend, address=address)) as records,
    ):
        for record in records:
            bar.update()
            yield record


def _previous_run(folder: Path) -> dict | None:
    try:
        doc = json.loads((folder / "suite.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    keys = ("jobs", "threads", "wall_seconds", "cells_run")
    if not all(k in doc for k in keys):
        return None
    return {k: doc.get(k) for k in (*keys, "commit")}


def _stale_cells(folder: Path, current: set[str]) -> list[str]:
    cells = folder / "cells"
    if not cells.is_dir():
        return []
    return sorted(p.name for p in cells.iterdir() if p.is_dir() and p.name not in current)


def results_table(folder: Path, records: list[CellRecord]):
    """One row per cell x trial x target x metric, with the spec as columns (long form: ``ResultRow``)."""
    import pandas as pd

    rows: list[ResultRow] = []
    for record in records:
        result = None
        if record.status == "ok":
            document = json.loads((folder / "cells" / record.key / "run" / "metrics.json").read_text())
            result = RunResult.from_document(document)
        rows += result_rows(record, result)
    return pd.DataFrame([row.to_row() for row in rows])
