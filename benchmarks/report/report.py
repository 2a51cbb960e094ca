"""``bench report``: ``report.md`` and a self-contained ``report.html`` for a suite's folder.

Everything here is read from the suite's results (``results.parquet``, the cells' run folders);
the findings are computed from those numbers, never written by hand. The package's modules, in the
order a report is made: ``aggregate`` (results -> cell rows), ``ranking`` (estimators compared),
``tables``, ``thesis`` (the thesis's published figures beside ours, labelled as the thesis's),
``figures`` and ``render`` (markdown and HTML). This module finds the folder and puts them together.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from benchmarks.harness import metrics, suite_files
from benchmarks.harness.suite_runner import RESULTS
from simulation.errors import ConfigError
from simulation.vocabulary import PROFILES

from . import aggregate, figures, ranking, render, tables, thesis

#: The first line of a quick-profile report: its numbers test the pipeline, they are not results.
QUICK_BANNER = (
    "quick profile: a smoke test of the pipeline, not a result; the thesis comparison is left out "
    "(run the suite on the paper profile for that)"
)


def find_suite_folder(suite: str, profile: str | None = None) -> Path:
    """The folder ``bench report SUITE`` reads: ``suite`` itself when it is a folder, else the suite's
    folder in the cache for ``profile``, or for the one profile it has been run on when none is given."""
    from benchmarks.harness.suite import load
    from simulation import cache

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
    boundary = aggregate.boundary_series(ranking.boundary_lines(rows), docs)
    drawn = figures.suite_figures(folder / "figures", rows, docs, boundary)
    # A quick profile is a smoke test of the pipeline: its numbers mean nothing beside the thesis's.
    smoke_test = suite_doc.get("profile") == "quick"
    compared = ranking.findings(ranking.comparable(rows), {n: d.predictions for n, d in docs.items()})
    document = render.Document(
        title=f"Report: {suite_doc['suite']}",
        banner=QUICK_BANNER if smoke_test else "",
        notes=[_stamp(suite_doc), _cost(results, suite_doc), _version_note(suite_doc)],
        sections=_sections(rows, docs, smoke_test),
        lists=[
            ("Estimators compared (computed from the numbers above)", compared),
            (
                "The thesis's conclusions on our data (computed from the numbers above)",
                [] if smoke_test else thesis.findings(rows),
            ),
        ],
        closing=(
            [f"{len(suite_doc['stale_cells'])} cell folder(s) from another code version or spec are not included."]
            if suite_doc.get("stale_cells")
            else []
        ),
        figures=drawn,
    )
    md_path.write_text(render.markdown(document))
    html_path.write_text(render.html_page(document, suite_doc["suite"]))
    stamp_path.write_text(inputs)
    return md_path, html_path


def _sections(
    rows: list[aggregate.CellRow], docs: dict[str, aggregate.CellDocument], smoke_test: bool
) -> list[render.Section]:
    """The table sections in the report's order: the ranking, σ against window, the cells, then the
    thesis's Table 5.1 and (not for a smoke test) its published figures."""
    out = []
    ranked = tables.ranking_table(rows, docs)
    if ranked:
        out.append(
            render.Section(
                ranked[0],
                ranked[1],
                "Sorted by the mean over targets of the selected trial's test σ "
                "(normalised; the selected trial has the lowest validation loss). Beside it, the mean of "
                "the trials' σ with a 95 % bootstrap interval (a single trial has none). σ far / "
                f"near: more / less than {metrics.NEAR_BOUNDARY_M} m from a segment boundary. Predict: "
                "median time to estimate one window at a time, as a walking agent would.",
            )
        )
    by_window = tables.window_table(rows)
    if by_window:
        out.append(
            render.Section(
                "σ against window, per estimator",
                by_window,
                "The selected trial's test σ (normalised) at each window it was run at.",
            )
        )
    n_test = next(iter(docs.values())).metrics["n_test"] if docs else 0
    out.append(
        render.Section(
            "Cells",
            tables.cells_table(rows),
            "Validation loss: lowest over trials, and the mean over trials with a "
            "95 % bootstrap interval. Test errors (μ, σ) are the selected trial's (lowest validation loss) on "
            f"{n_test} test windows, normalised by the training labels' σ, and σ in physical units.",
        )
    )
    table_5_1 = thesis.table_5_1(rows, with_thesis=not smoke_test)
    if table_5_1:
        out.append(
            render.Section(
                "Table 5.1 on our data: validation losses per trial, shared against separate",
                table_5_1,
                "" if smoke_test else "The last column is the thesis's own Table 5.1.",
            )
        )
    published = None if smoke_test else thesis.comparison_table(rows)
    if published:
        out.append(
            render.Section(
                "Beside the thesis's published figures",
                published,
                "Thesis columns: the lowest validation loss and the test σ from the captions of Figs. 5.3–5.11 "
                f"(normalised units). The thesis's mean-label validation loss was {thesis.MEAN_BASELINE_VAL_LOSS}.",
            )
        )
    return out


def _stamp(suite_doc: dict[str, Any]) -> str:
    """Which suite, data, code and command made these results."""
    commit = suite_doc.get("commit") or "not recorded"
    return (
        f"Suite `{suite_doc['suite']}` on the `{suite_doc['profile']}` profile, "
        f"dataset {suite_doc['dataset_hash'][:16]}, "
        f"code {suite_doc['code_version']}, commit {commit}; produced by `bench suite {suite_doc['suite']} --profile "
        f"{suite_doc['profile']} --jobs {suite_doc['jobs']}` ({suite_doc['wall_seconds']:.0f} s wall for the "
        f"{suite_doc['cells_run']} cells it ran; {suite_doc['cell_seconds']:.0f} s in cells in all)."
    )


def _cost(results: Any, suite_doc: dict[str, Any]) -> str:
    """How the cells' time splits between the estimators' fit() and the harness ("" with no time)."""
    train_total = float(results.loc[results["metric"] == "train_seconds", "value"].sum())
    cell_total = float(sum(c.get("seconds") or 0 for c in suite_doc["cells"]))
    if not cell_total:
        return ""
    return (
        f"Time in cells: {cell_total:.0f} s, of which {train_total:.0f} s ({train_total / cell_total:.0%}) in the "
        f"estimators' fit(); the rest is the harness (data loading, testing, writing)."
    )


def _version_note(suite_doc: dict[str, Any]) -> str:
    """A note when the code reading the results is not the code that made them ("" when it is)."""
    from benchmarks.harness.runner import code_version

    current = code_version()
    if current == suite_doc["code_version"]:
        return ""
    return (
        f"These results were made by code version {suite_doc['code_version']}; the code reading them "
        f"now is {current}. A rerun of the suite would run its cells again."
    )


def _inputs_digest(folder: Path, suite_doc: dict[str, Any]) -> str:
    """What a report is made from: the results table, the suite document and the report package's code."""
    digest = hashlib.sha256((folder / RESULTS).read_bytes())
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
