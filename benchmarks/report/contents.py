"""What a report says, as a ``render.Document``: the notes under its title (which suite, data and code
made the results; where the cells' time went; whether other code made them), its table sections in
order, and its lists of findings. Every sentence's numbers come from the rows and documents given."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from walkbench.harness import metrics
from walkbench.harness import online as online_metrics
from walkbench.harness.timing import Conditions

from . import augmentation, calibration, closed_loop, ranking, render, robustness, tables, thesis, thesis_gap
from .aggregate import CellDocument, CellRow

#: The first line of a quick-profile report: its numbers test the pipeline, they are not results.
QUICK_BANNER = (
    "quick profile: a smoke test of the pipeline, not a result; the thesis comparison is left out "
    "(run the suite on the paper profile for that)"
)


def document(
    suite_doc: dict[str, Any],
    results: pd.DataFrame,
    rows: list[CellRow],
    docs: dict[str, CellDocument],
    drawn: list[tuple[Path, str]],
    shifted: robustness.Matrix | None = None,
    loop: closed_loop.Loop | None = None,
    conditions: thesis_gap.Conditions | None = None,
) -> render.Document:
    """The report of a suite: ``suite.json``'s document, the long-form results, the cell rows and
    documents made from them, the figures drawn from them (files and captions), and what the suite
    measured beside its cells (robustness shifts, closed loop, the thesis's test conditions)."""
    conditions = conditions or thesis_gap.Conditions(None, None, None)
    # A quick profile is a smoke test of the pipeline: its numbers mean nothing beside the thesis's.
    smoke_test = suite_doc.get("profile") == "quick"
    ranked = closed_loop.ranking(loop, rows, docs) if loop is not None else []
    return render.Document(
        title=f"Report: {suite_doc['suite']}",
        banner=QUICK_BANNER if smoke_test else "",
        notes=[_stamp(suite_doc), _cost(results, suite_doc), _version_note(suite_doc)],
        sections=_loop_sections(loop, ranked)
        + _robustness_sections(shifted)
        + _sections(rows, docs, smoke_test)
        + _gap_sections(rows, conditions, smoke_test),
        lists=_lists(rows, docs, shifted, loop, ranked, conditions, smoke_test),
        closing=(
            [f"{len(suite_doc['stale_cells'])} cell folder(s) from another code version or spec are not included."]
            if suite_doc.get("stale_cells")
            else []
        ),
        figures=drawn,
    )


def _lists(
    rows: list[CellRow],
    docs: dict[str, CellDocument],
    shifted: robustness.Matrix | None,
    loop: closed_loop.Loop | None,
    ranked: list[closed_loop.Ranked],
    conditions: thesis_gap.Conditions,
    smoke_test: bool,
) -> list[tuple[str, list[str]]]:
    """The report's computed findings, each list under its heading."""
    compared = ranking.findings(ranking.comparable(rows), {n: d.predictions for n, d in docs.items()})
    return [
        (
            "The closed loop (computed from the tables above)",
            closed_loop.findings(loop, ranked) if loop is not None else [],
        ),
        ("Estimators compared (computed from the numbers above)", compared),
        ("How far to trust each σ (computed from the calibration table)", calibration.findings(rows)),
        (
            "Robustness (computed from the matrix above)",
            [
                *robustness.findings(shifted),
                *augmentation.augmentation_findings(shifted, rows),
                *augmentation.seed_findings(shifted, rows),
                *robustness.coverage_findings(shifted, rows),
            ]
            if shifted is not None
            else [],
        ),
        (
            "The thesis's conclusions on our data (computed from the numbers above)",
            (
                []
                if smoke_test
                else [
                    *thesis.findings(rows),
                    *thesis.below_thesis_findings(rows),
                    *thesis.unseen_findings(rows),
                    *thesis.stance_findings(rows),
                    *thesis_gap.long_segment_findings(rows, docs),
                ]
            ),
        ),
        (
            "The gap to the thesis's σ taken apart (computed from the tables above)",
            [] if smoke_test else thesis_gap.decomposition(rows, docs, conditions),
        ),
    ]


def _loop_sections(loop: closed_loop.Loop | None, ranked: list[closed_loop.Ranked]) -> list[render.Section]:
    """The closed loop's tables, first in a suite with grounds (none without)."""
    if loop is None:
        return []
    n = {s.walks for s in loop.stats.values()}
    walks = f"{min(n)}" if len(n) == 1 else f"{min(n)}–{max(n)}"
    return [
        render.Section(
            "Closed loop: the estimators ranked by the falls they prevent",
            closed_loop.ranking_table(ranked, loop),
            f"Each estimator's model drives the terrain-aware SIMBICON on every ground ({walks} walks a ground, the "
            "same walks for every walker). Falls prevented: blind's falls on the ground less the estimator's, on "
            "the same walks; the share of the oracle's: its falls prevented over the oracle's, every ground "
            "together. Offline σ: the same model's mean normalised test σ over both targets, and its median "
            "detection delay of a slope change, on the test walks of its own training data.",
        ),
        render.Section(
            "Closed loop: falls on each ground",
            closed_loop.falls_table(loop),
            "Walks that fell, with the 95 % Wilson interval of the rate, and falls per kilometre walked.",
        ),
        render.Section(
            "Closed loop: speed, stalls, the belief's error and the estimator's cost",
            closed_loop.gait_table(loop),
            "Mean forward speed (a walk that fell, up to its fall) and the walks that stalled (the hip under "
            "0.3 m/s over some 10 s), the belief's mean error σ against the truth under the hip while it held "
            "one, the samples whose belief was clipped to the law's range, and the estimator's update latency "
            "(median of the walks' p50, largest p99; one thread in a worker beside the walk's physics).",
        ),
    ]


def _robustness_sections(shifted: robustness.Matrix | None) -> list[render.Section]:
    """The robustness matrix's tables, first in a suite with shifts (none without)."""
    if shifted is None or not shifted.ratios:
        return []
    return [
        render.Section(
            "Robustness: σ under each shift relative to the estimator's own in-distribution σ",
            robustness.ratio_table(shifted),
            "Each finished cell's selected model, tested on each shift's test windows (as many as in distribution, "
            "evenly spaced): new walks on other "
            "ground (terrain) or the in-distribution test walks with changed sensors. The ratio of its test σ "
            "there to its test σ in distribution, with a 95 % bootstrap interval over whole test walks (the same walks "
            "for both sides of a sensor shift, each side's own for a terrain shift; none with fewer than "
            f"{robustness.MIN_WALKS} walks). Shifts: "
            + "; ".join(f"{name}: {description}" for name, description, _ in shifted.shifts)
            + ".",
        ),
        render.Section(
            "Robustness: RMSE under each shift relative to in distribution",
            robustness.rmse_table(shifted),
            "As above for the RMSE, which also counts a bias the shift causes (σ does not): ground softer than "
            "any the estimator was trained on can leave every estimate too stiff by the same amount.",
        ),
        render.Section(
            "Robustness: RMSE in distribution and under each shift",
            robustness.absolute_table(shifted),
            "The RMSEs those ratios divide (normalised units): an estimator that degrades least need not be the "
            "most accurate under a shift.",
        ),
    ] + _coverage_section(shifted)


def _coverage_section(shifted: robustness.Matrix) -> list[render.Section]:
    """Whether each predictive σ still covers under each shift (none without an estimator that has one)."""
    table = robustness.coverage_table(shifted)
    if table is None:
        return []
    return [
        render.Section(
            "Robustness: does the predictive σ still cover?",
            table,
            "The share of test windows whose truth lies within 1.96 σ of the estimate (nominal 0.95) and the "
            "Gaussian negative log-likelihood a window (nats, normalised units), in distribution and under each "
            "shift. σ was calibrated on in-distribution validation walks only: a share far below 0.95 under a "
            "shift is an estimate that does not know it has become worse.",
        )
    ]


def _sections(rows: list[CellRow], docs: dict[str, CellDocument], smoke_test: bool) -> list[render.Section]:
    """The table sections in the report's order: the ranking, the online modes, the σ calibration, σ
    against window, the cells, then the thesis's Table 5.1 and (not for a smoke test) the seen and
    unseen labels and its published figures. A section without rows is left out."""
    sections = [
        _ranking_section(rows, docs),
        _online_section(rows, docs),
        _calibration_section(rows),
        _window_section(rows),
        _cells_section(rows, docs),
        _table_5_1_section(rows, smoke_test),
    ]
    if not smoke_test:
        sections += [_observability_section(rows), _published_section(rows)]
    return [section for section in sections if section is not None]


def _ranking_section(rows: list[CellRow], docs: dict[str, CellDocument]) -> render.Section | None:
    ranked = tables.ranking_table(rows, docs)
    if not ranked:
        return None
    return render.Section(
        ranked[0],
        ranked[1],
        "Sorted by the mean over targets of the selected trial's test σ "
        "(normalised; the selected trial has the lowest validation loss). Beside it, the mean of "
        "the trials' σ with a 95 % bootstrap interval (a single trial has none). σ far / "
        f"near: more / less than {metrics.NEAR_BOUNDARY_M} m from a segment boundary. Predict: "
        "median time to estimate one window at a time, as a walking agent would, on one thread. Update "
        "p50: the median time of one streaming update on one thread in the estimator's first online mode, "
        f"against the 33 ms a sample takes at 30 Hz. {_timed_under(docs)}"
        "Delay median: over the boundaries of every test walk, the time from "
        "the hip crossing a boundary until the online estimate stays within "
        f"{online_metrics.DETECTION_TOLERANCE:.0%} of the label's jump of the new label for "
        f"{online_metrics.DETECTION_HOLD_S} s (one that never does counts until the next boundary, "
        "'unsettled'); n/a: a run made without online metrics.",
    )


def _online_section(rows: list[CellRow], docs: dict[str, CellDocument]) -> render.Section | None:
    modes = tables.online_modes_table(rows, docs)
    if not modes:
        return None
    return render.Section(
        modes[0],
        modes[1],
        "Each estimator's selected model streamed over every sample of every test walk in each mode it "
        "runs online in (exact: a window of the last samples handed to predict; stateful: the hidden "
        "state or the filters carried from sample to sample). Update: one sample in, one estimate out, "
        "on one thread after a warm-up. σ: the error σ of those estimates (normalised), over every test "
        "sample that has one (exact has none before a walk's first window fills), so it differs a little "
        "from the ranking's σ over the evenly spaced test windows. Delays as in the ranking. Cover 95 %: the "
        "share of those estimates whose truth lies within 1.96 σ of the predictive σ the mode gives "
        "(–: none, or a run made before runs measured it).",
    )


def _calibration_section(rows: list[CellRow]) -> render.Section | None:
    calibrated = calibration.calibration_table(rows)
    if not calibrated:
        return None
    low, high = calibration.COVERAGE_95_BAND
    return render.Section(
        calibrated[0],
        calibrated[1],
        "How far to trust each estimator's predictive σ (the selected trial's, calibrated on validation "
        "walks, never on test ones): the share of test windows whose truth lies in μ ± σ (nominal 68 %) "
        f"and in μ ± 1.96 σ (nominal 95 %; the goal is {low:.2f}–{high:.2f}); the Gaussian negative "
        "log-likelihood a window (nats, normalised units; lower is better); the standard deviation of "
        "error / σ (1 for a calibrated σ; above 1, too narrow).",
    )


def _window_section(rows: list[CellRow]) -> render.Section | None:
    by_window = tables.window_table(rows)
    if not by_window:
        return None
    return render.Section(
        "σ against window, per estimator",
        by_window,
        "The selected trial's test σ (normalised) at each window it was run at.",
    )


def _cells_section(rows: list[CellRow], docs: dict[str, CellDocument]) -> render.Section:
    n_test = next(iter(docs.values())).metrics["n_test"] if docs else 0
    return render.Section(
        "Cells",
        tables.cells_table(rows),
        "Validation loss: lowest over trials, and the mean over trials with a "
        "95 % bootstrap interval. Test errors (μ, σ) are the selected trial's (lowest validation loss) on "
        f"{n_test} test windows, normalised by the training labels' σ, and σ in physical units.",
    )


def _table_5_1_section(rows: list[CellRow], smoke_test: bool) -> render.Section | None:
    table_5_1 = thesis.table_5_1(rows, with_thesis=not smoke_test)
    if not table_5_1:
        return None
    return render.Section(
        "Table 5.1 on our data: validation losses per trial, shared against separate",
        table_5_1,
        "" if smoke_test else "The last column is the thesis's own Table 5.1.",
    )


def _observability_section(rows: list[CellRow]) -> render.Section | None:
    observed = thesis.observability_table(rows)
    if not observed:
        return None
    return render.Section(
        "Seen and unseen labels",
        observed,
        "The selected trial's test σ (normalised) over the windows whose label could be sensed at "
        "their last sample (a sole vertex touches, or has touched since the hip entered it, the segment "
        "under the hip) and over those whose could not, and the share of the latter.",
    )


def _published_section(rows: list[CellRow]) -> render.Section | None:
    published = thesis.comparison_table(rows)
    if not published:
        return None
    return render.Section(
        "Beside the thesis's published figures",
        published,
        "Thesis columns: the lowest validation loss and the test σ from the captions of Figs. 5.3–5.11 "
        f"(normalised units). The thesis's mean-label validation loss was {thesis.MEAN_BASELINE_VAL_LOSS}.",
    )


def _gap_sections(rows: list[CellRow], conditions: thesis_gap.Conditions, smoke_test: bool) -> list[render.Section]:
    """The thesis comparison made fair: both units, the contiguous stretches, the label spread, and the
    oracle references (the last in every report whose suite wrote them; the others not for a smoke test)."""
    length, stride = thesis_gap.stretch_plan(conditions)
    candidates = [
        (
            "The thesis's σ in both units",
            thesis_gap.units_table(rows),
            "Normalised: each σ by its own training labels' σ (ours by ours, the thesis's by the thesis's "
            f"{thesis_gap.THESIS_LABEL_SIGMA['slope']}° and {thesis_gap.THESIS_LABEL_SIGMA['compliance']} N/m, from "
            "its 0.1 σ of section 5.2). Physical: the same errors in degrees and N/m, the thesis's its normalised σ "
            "times its training σ. The physical ratio is the like-for-like one: it does not depend on how widely "
            "each training set's labels spread.",
        ),
        (
            "The thesis's test condition: σ over contiguous stretches",
            thesis_gap.stretch_table(rows, conditions),
            f"The thesis tested on one stretch of 2000 samples. Here each selected model estimates at every test "
            f"sample whose window has filled, the test walks joined in order (each join a reset), and σ "
            f"(normalised) is taken over every stretch of {length} consecutive estimates, one starting every "
            f"{stride}: its distribution, and the share of stretches at or below the thesis's σ.",
        ),
        (
            "The label spread of the evaluation walks",
            thesis_gap.spread_table(conditions),
            "The loss of predicting the training labels' mean on the validation walks (labels z-scored by the "
            "training statistics) and the root-mean-square deviation of their labels from the training mean it "
            "implies (the loss's square root times the training σ); the thesis's from its quoted mean-label "
            "losses (sections 5.3.1, 5.3.2) and its training σ.",
        ),
    ]
    sections = [] if smoke_test else [render.Section(t, table, text) for t, table, text in candidates if table]
    oracle = thesis_gap.oracle_table(rows, conditions)
    if oracle:
        sections.append(
            render.Section(
                "The floor that label timing sets: oracle references (not estimators, not ranked)",
                oracle,
                "The hip's label predicted from the simulator's truth that the sensors could reveal, never "
                "looking ahead: the label of the stance foot's segment; of the segment a sole touched last (the "
                "hip's once a sole has touched it since the hip entered it, before that the one behind); and "
                "the same, with the terrain's pattern (m1, 0, −m1; stiffness drawn anew) guessing the unseen "
                "segment. Scored on the same 2,000 test windows as the cells, normalised by the training σ; "
                f"far / near: more / less than {metrics.NEAR_BOUNDARY_M} m from a boundary.",
            )
        )
    return sections


def _stamp(suite_doc: dict[str, Any]) -> str:
    """Which suite, data, code and command made these results."""
    commit = suite_doc.get("commit") or "not recorded"
    return (
        f"Suite `{suite_doc['suite']}` on the `{suite_doc['profile']}` profile, "
        f"dataset {suite_doc['dataset_hash'][:16]}, "
        f"code {suite_doc['code_version']}, commit {commit}; produced by "
        f"`bench suite {_suite_argument(suite_doc)} --profile {suite_doc['profile']} --jobs {suite_doc['jobs']}` "
        f"({suite_doc['wall_seconds']:.0f} s wall for the {suite_doc['cells_run']} cells it ran; "
        f"{suite_doc['cell_seconds']:.0f} s in cells in all)."
    )


def _suite_argument(suite_doc: dict[str, Any]) -> str:
    """What ``bench suite`` takes to run this suite again: a shipped suite's name, else its file."""
    from walkbench.harness.suite import known_suites

    name, file = str(suite_doc["suite"]), suite_doc.get("file")
    if not isinstance(file, str) or not file:
        return name
    path = Path(file)  # a shipped suite's file is under another checkout's path on another machine
    shipped = path.parent.name == "suites" and path.name == f"{name}.toml" and name in known_suites()
    return name if shipped else file


def _timed_under(docs: dict[str, CellDocument]) -> str:
    """The machine's load while the cells' latencies were timed, as a sentence ("" where none says)."""
    states = [c for d in docs.values() if (c := Conditions.from_document(d.metrics.get("timing"))) is not None]
    loads = [c.load for c in states if c.load is not None]
    if not loads:
        return ""
    cores = sorted({c.cores for c in states})
    spread = f"{min(loads):.2f}" if min(loads) == max(loads) else f"{min(loads):.2f}–{max(loads):.2f}"
    return (
        f"The machine's 1-minute load when the cells timed these: {spread} on "
        f"{'/'.join(map(str, cores))} core(s); under load the same call takes longer. "
    )


def _cost(results: pd.DataFrame, suite_doc: dict[str, Any]) -> str:
    """How the cells' time splits between the estimators' fit() and the harness ("" with no time)."""
    train_total = float(results.loc[results["metric"] == "train_seconds", "value"].sum())
    test_total = float(results.loc[results["metric"] == "test_seconds", "value"].sum())
    cell_total = float(sum(c.get("seconds") or 0 for c in suite_doc["cells"]))
    if not cell_total:
        return ""
    tested = (
        f", {test_total:.0f} s ({test_total / cell_total:.0%}) in their predictions on the test and validation windows"
        if test_total
        else ""
    )
    return (
        f"Time in cells: {cell_total:.0f} s, of which {train_total:.0f} s ({train_total / cell_total:.0%}) in the "
        f"estimators' fit(){tested}; the rest is the harness (data loading, online streaming, writing)."
    )


def _version_note(suite_doc: dict[str, Any]) -> str:
    """A note when the code reading the results is not the code that made them ("" when it is)."""
    from walkbench.harness.versions import code_version

    current = code_version()
    if current == suite_doc["code_version"]:
        return ""
    return (
        f"These results were made by code version {suite_doc['code_version']}; the code reading them "
        f"now is {current}. A rerun of the suite would run its cells again."
    )
