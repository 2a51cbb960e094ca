"""The report's online columns (n/a for runs without them), the σ-since-boundary figure, and the
thesis report's seen / unseen split with the share of the gap the unseen windows carry."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from walkbench.report import fig_boundary, fig_labels, online, ranking, tables, thesis
from walkbench.report.aggregate import CellDocument, CellRow, TargetErrors


def _row(estimator: str, *, label: str | None = "hip", seen: tuple[float, float, float] | None = None) -> CellRow:
    std_seen, std_unseen, share = seen or (np.nan, np.nan, np.nan)

    def target(sigma: float) -> TargetErrors:
        return TargetErrors(
            mean=0.0, std=sigma, std_ci=(sigma, sigma), std_seen=std_seen, std_unseen=std_unseen, share_unseen=share
        )

    return CellRow(
        cell=estimator,
        status="ok",
        estimator=estimator,
        window=30,
        width=128,
        features="all",
        targets="both",
        label_source=label,
        val_min=0.1,
        val_trials=(0.1,),
        errors={"slope": target(0.12), "compliance": target(0.15)},
    )


def _online(p50: float) -> dict:
    part = {
        "latency_us": {"p50": p50, "p99": 2 * p50},
        "detection_delay_s": {
            "slope": {"median": 0.42, "p90": 0.9, "censored": 0, "n_boundaries": 8, "n_left_out": 1},
            "compliance": {"median": 1.25, "p90": 2.0, "censored": 3, "n_boundaries": 8, "n_left_out": 0},
        },
        "std": {"slope": 0.2, "compliance": 0.3},
        "std_by_time_since_boundary": {"edges_s": [0.0, 0.5, 1.0], "slope": [0.4, 0.1], "compliance": [0.5, None]},
    }
    return {"modes": ["stateful"], "budget_us": 1e6 / 30, "stateful": part}


def _docs(**online_by_cell) -> dict[str, CellDocument]:
    metrics = {"predict_us_per_window": 100.0}
    return {
        name: CellDocument({**metrics, **({"online": doc} if doc else {})}, pd.DataFrame())
        for name, doc in online_by_cell.items()
    }


def test_the_ranking_shows_the_first_modes_latency_against_the_budget_and_n_a_for_an_older_run():
    rows = [_row("lstm"), _row("mlp")]
    _, (header, body) = tables.ranking_table(rows, _docs(lstm=_online(70.0), mlp=None))
    by_name = {line[1]: dict(zip(header, line)) for line in body}
    assert by_name["lstm"]["update p50 (online mode)"] == "0.07 ms (0.21 % of 33 ms), stateful"
    assert by_name["lstm"]["slope delay median"] == "0.42 s"
    assert by_name["lstm"]["compliance delay median"] == "1.25 s, 3/8 unsettled"
    assert {by_name["mlp"][k] for k in header[-3:]} == {online.NOT_AVAILABLE}
    fast = online.summary({"online": _online(6.9)})
    assert online.latency_text(fast) == "0.0069 ms (0.021 % of 33 ms), stateful"


def test_the_online_table_has_a_line_for_every_mode_of_every_ranked_estimator():
    two_modes = _online(700.0)
    two_modes["modes"] = ["exact", "stateful"]
    two_modes["exact"] = {**two_modes["stateful"], "std": {"slope": 0.25, "compliance": 0.35}}
    two_modes["stateful"] = {
        **two_modes["stateful"],
        "latency_us": {"p50": 35.0, "p99": 80.0},
        "coverage_95": {"slope": 0.951, "compliance": None},
    }
    title, (header, body) = tables.online_modes_table([_row("lstm"), _row("mlp")], _docs(lstm=two_modes, mlp=None))
    assert title == "Online at window 30: every streaming mode on the same test walks"
    lines = [dict(zip(header, line)) for line in body]
    assert [(line["estimator"], line["mode"]) for line in lines] == [("lstm", "exact"), ("lstm", "stateful")]
    assert lines[0]["update p50 / p99 (µs)"] == "700 / 1,400" and lines[0]["share of 33 ms"] == "2.1 %"
    assert (lines[0]["slope σ"], lines[1]["slope σ"]) == ("0.2500", "0.2000")
    assert lines[1]["update p50 / p99 (µs)"] == "35.0 / 80.0"
    assert lines[1]["compliance delay median / p90 (s)"] == "1.25 / 2.00"
    # The coverage where the mode measured one; a dash for a mode without a sigma or an older run.
    assert (lines[1]["slope cover 95 %"], lines[1]["compliance cover 95 %"]) == ("0.951", "–")
    assert lines[0]["slope cover 95 %"] == "–"
    assert tables.online_modes_table([_row("mlp")], _docs(mlp=None)) is None  # runs made without online


def test_the_cells_table_names_the_label_source_only_where_a_cell_uses_the_stance_foot():
    header, _ = tables.cells_table([_row("lstm"), _row("mlp", label=None)])
    assert "label" not in header
    header, body = tables.cells_table([_row("lstm"), _row("lstm", label="stance"), _row("mlp", label=None)])
    assert [dict(zip(header, line))["label"] for line in body] == ["hip", "stance", "hip"]


def test_cells_labelled_by_the_stance_foot_are_not_ranked_with_the_hips():
    table = ranking.comparable([_row("lstm"), _row("gru", label="stance"), _row("mlp", label=None)])
    assert set(table) == {"lstm", "mlp"}  # no label: results made before labels had a source


def test_sigma_since_boundary_lines_come_from_each_cells_first_mode_and_are_drawn(tmp_path):
    rows = [_row("lstm"), _row("mlp")]
    series = online.since_boundary_series(fig_labels.online_lines(rows), _docs(lstm=_online(70.0), mlp=None))
    centres, sigma = series["slope"]["LSTM, stateful"]
    np.testing.assert_allclose(centres, [0.25, 0.75])
    np.testing.assert_allclose(sigma, [0.4, 0.1])
    assert np.isnan(series["compliance"]["LSTM, stateful"][1][1]) and len(series["slope"]) == 1
    path = fig_boundary.since_boundary_figure(tmp_path / "since.png", series)
    assert path.stat().st_size > 0


def test_the_share_of_the_gap_the_unseen_windows_carry():
    # σ 0.12 against the thesis's 0.084: a gap of 0.036; the seen windows alone have σ 0.093.
    assert thesis.unseen_share_of_gap(0.12, 0.093, 0.084) == pytest.approx(0.027 / 0.036)
    assert np.isnan(thesis.unseen_share_of_gap(0.08, 0.07, 0.084))  # below the thesis's: no gap


def test_the_thesis_report_says_how_much_of_the_gap_the_unseen_windows_carry():
    shared = replace(_row("lstm", seen=(0.093, 0.2, 0.25)), cell="shared")
    lines = thesis.unseen_findings([shared])
    assert lines[0] == (
        "slope: if the 25 % of test windows whose label was unseen (σ 0.200) had the seen windows' error, "
        "σ would be 0.093 instead of 0.120: 75% of the gap to the thesis's 0.084."
    )
    assert lines[1].startswith("compliance: if") and "of the gap to the thesis's 0.113" in lines[1]
    header, body = thesis.observability_table([shared])
    assert body[0][:5] == ["shared (Fig. 5.3)", "0.1200", "0.0930", "0.2000", "0.250"]
    older = replace(_row("lstm"), cell="shared")  # no label_seen in its dataset
    assert thesis.observability_table([older]) is None and thesis.unseen_findings([older]) == []


def test_the_thesis_report_sets_the_stance_label_network_against_the_hip_label_one():
    def cell(name: str, label: str, sigma: float, far: float) -> CellRow:
        errors = {t: TargetErrors(mean=0.0, std=sigma, std_far=far) for t in ("slope", "compliance")}
        return replace(_row("lstm", label=label), cell=name, errors=errors)

    hip, stance = cell("shared", "hip", 0.17, 0.07), cell("stance_label", "stance", 0.12, 0.06)
    lines = thesis.stance_findings([hip, stance])
    assert lines[0] == (
        "slope, labels from the stance foot's segment: σ 0.120 (far from a boundary 0.060) against 0.170 with "
        "the hip's labels (far 0.070): it moves 50% of the way from the hip-label σ toward the hip-label σ far "
        "from a boundary."
    )
    assert len(lines) == 2 and thesis.stance_findings([hip]) == []
    # A stance-label cell is another experiment: the window sweep leaves it out.
    assert [r.cell for r in thesis.ablation([hip, stance], "window")] == ["shared"]


def test_a_suite_of_one_estimator_gets_the_online_table_at_the_default_window():
    title, (_, body) = tables.online_modes_table([_row("lstm")], _docs(lstm=_online(35.0)))
    assert title.startswith("Online at window 30") and [line[:2] for line in body] == [["lstm", "stateful"]]


def test_a_share_of_unseen_windows_under_one_percent_is_printed_as_it_is():
    shared = replace(_row("lstm", seen=(0.167, 0.867, 0.0015)), cell="shared")
    assert "the 0.15 % of test windows whose label was unseen" in thesis.unseen_findings([shared])[0]
