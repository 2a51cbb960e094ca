"""``bench report``: ``report.md`` and a self-contained ``report.html`` for a suite's folder.

Everything here is read from the suite's results (``results.parquet``, the cells' run folders);
the findings are computed from those numbers, never written by hand. The package's modules, in the
order a report is made: ``aggregate`` (results -> cell rows), ``ranking`` (estimators compared),
``tables``, ``thesis`` (the thesis's published figures beside ours, labelled as the thesis's),
``figures``, ``contents`` (what the report says) and ``render`` (markdown and HTML). This module finds
the folder, puts them together and writes the files.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from walkbench.harness import suite_files
from walkbench.harness.loop_runner import LOOP_TABLE
from walkbench.harness.references import REFERENCES
from walkbench.harness.shift_runner import SHIFTS_TABLE
from walkbench.harness.stretches import STRETCHES_TABLE
from walkbench.harness.suite_files import RESULTS
from walkbench.simulation import outputs
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.replace import new_file
from walkbench.simulation.vocabulary import PROFILES

from . import aggregate, closed_loop, contents, fig_labels, figures, online, render, robustness, thesis_gap

QUICK_BANNER = contents.QUICK_BANNER


def find_suite_folder(suite: str, profile: str | None = None) -> Path:
    """The folder ``bench report SUITE`` reads: ``suite`` itself when it is a folder, else the suite's
    folder in the cache for ``profile``, or for the one profile it has been run on when none is given."""
    from walkbench.harness.suite import load
    from walkbench.simulation import cache

    if Path(suite).is_dir():
        return Path(suite)
    if profile is not None and profile not in PROFILES:
        raise ConfigError(f"unknown profile {profile!r}; known: {', '.join(PROFILES)}")
    name = load(suite).name
    root = cache.cache_root() / "suites"
    found = [p for p in PROFILES if (root / f"{name}-{p}").is_dir()]
    run_it = f"run `bench suite {suite}{f' --profile {profile}' if profile else ''}` first"
    if profile is not None:
        if profile not in found:
            have = f"; it has been run on: {', '.join(found)}" if found else ""
            raise ConfigError(f"suite {name} has no {profile} results in {root}{have}; {run_it}")
        return root / f"{name}-{profile}"
    if not found:
        raise ConfigError(f"suite {name} has no results in {root}; {run_it}")
    if len(found) > 1:
        raise ConfigError(f"suite {name} has results for the profiles {', '.join(found)}; choose one with --profile")
    return root / f"{name}-{found[0]}"


def write_report(folder: str | Path) -> tuple[Path, Path]:
    """Write ``report.md``, ``report.html`` and ``figures/`` into a suite folder (nothing when the
    report there was made from the same results by the same code)."""
    folder = Path(folder)
    suite_path = folder / "suite.json"
    if not suite_path.is_file() or not (folder / RESULTS).is_file():
        raise ConfigError(f"{folder} is not a finished suite folder (no suite.json / {RESULTS})")
    suite_doc = suite_files.read_suite_doc(folder)
    md_path, html_path = folder / "report.md", folder / "report.html"
    stamp_path = folder / ".report-inputs"
    inputs = _inputs_digest(folder, suite_doc)
    if md_path.is_file() and html_path.is_file() and stamp_path.is_file() and stamp_path.read_text() == inputs:
        return md_path, html_path  # nothing changed since the report was written
    results = suite_files.read_results(folder, RESULTS)
    rows = aggregate.cell_rows(results, suite_doc)
    docs = aggregate.cell_documents(folder, suite_doc)
    outputs.claim(folder, outputs.SUITE, "suite folder")  # before anything is written: all in it walkbench's
    boundary = aggregate.boundary_series(fig_labels.boundary_lines(rows), docs)
    since = online.since_boundary_series(fig_labels.online_lines(rows), docs)
    # A quick profile is a smoke test: its figures leave the thesis's published numbers out, as its text does.
    with_thesis = suite_doc.get("profile") != "quick"
    shifted = robustness.matrix(folder, rows, docs, {c["name"]: c.get("key") for c in suite_doc["cells"]})
    drawn = figures.suite_figures(folder / "figures", rows, docs, boundary, since, with_thesis=with_thesis)
    if shifted is not None and shifted.ratios:
        drawn[:0] = figures.robustness_figures(folder / "figures", shifted)
    loop = closed_loop.read(folder)
    if loop is not None:
        drawn[:0] = figures.closed_loop_figures(folder / "figures", loop, closed_loop.ranking(loop, rows, docs))
    conditions = thesis_gap.read(folder)
    if with_thesis:
        drawn += figures.stretch_figure(folder / "figures", rows, conditions)
    content = contents.document(suite_doc, results, rows, docs, drawn, shifted, loop, conditions)
    for path, text in (
        (md_path, render.markdown(content)),
        (html_path, render.html_page(content, suite_doc["suite"])),
        (stamp_path, inputs),
    ):
        with new_file(path) as temporary:
            temporary.write_text(text)
    outputs.record(folder, outputs.SUITE, md_path, html_path, stamp_path, *(path for path, _ in drawn))
    return md_path, html_path


def _inputs_digest(folder: Path, suite_doc: dict[str, Any]) -> str:
    """What a report is made from: the results table, the suite document and the report package's code."""
    digest = hashlib.sha256((folder / RESULTS).read_bytes())
    for derived in (SHIFTS_TABLE, LOOP_TABLE, STRETCHES_TABLE, REFERENCES):
        if (folder / derived).is_file():
            digest.update((folder / derived).read_bytes())
    cells = [{k: c.get(k) for k in ("name", "key", "status", "reason", "error")} for c in suite_doc["cells"]]
    digest.update(
        json.dumps(
            [cells, suite_doc["code_version"], suite_doc["dataset_hash"], suite_doc.get("profile")], sort_keys=True
        ).encode()
    )
    digest.update(code_digest().encode())
    return digest.hexdigest()


def code_digest() -> str:
    """The source of every module of the report package (``benchmarks/report/*.py``, by name), read
    now: a report written by other report code is written again."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()
