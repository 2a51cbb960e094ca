"""The suite report's figures: their words (titles, legend entries and their order), their shared ranges
and ticks, which cells get a panel, and the files a report embeds."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from walkbench.report import (
    aggregate,
    fig_histograms,
    fig_labels,
    fig_scales,
    fig_sweep,
    fig_validation,
    figures,
    ranking,
    render,
)
from walkbench.report.aggregate import CellDocument, CellRow, TargetErrors
from walkbench.simulation.vocabulary import TARGETS


def _row(cell, estimator, window=30, slope=0.2, compliance=0.2, width=128, trials=(0.1,), params="{}"):
    def target(sigma):
        return TargetErrors(mean=0.01, std=sigma, std_phys=2 * sigma, std_ci=(sigma - 0.01, sigma + 0.01))

    return CellRow(
        cell=cell,
        status="ok",
        estimator=estimator,
        window=window,
        width=width,
        features="all",
        targets="both",
        params=params,
        val_trials=trials,
        val_min=min(trials),
        errors={"slope": target(slope), "compliance": target(compliance)},
    )


TUNED = '{"optimizer": "adamw"}'  # a cell's own hyperparameters: an entry of its own


@pytest.mark.parametrize(
    "name, window, title",
    [
        ("window[window=15]", 15, "window 15"),
        ("window30[estimator=lstm]", 30, "LSTM, window 30"),
        ("windows[window=3,estimator=gru]", 3, "GRU, window 3"),
        ("windows[window=3,estimator=mean]", 3, "mean label, window 3"),
        ("separate_slope", 30, "separate slope"),
        ("lstm_tuned", 30, "LSTM tuned"),
        ("ablation[features=state]", 30, "state features"),
        ("grid[estimator=myplugin,width=64]", 7, "myplugin, window 7, width 64"),
        ("odd[name", 30, "odd[name"),
    ],
)
def test_a_cell_s_title_reads_as_words_not_code(name, window, title):
    assert fig_labels.cell_title(name, _row(name, "lstm", window=window)) == title


def test_an_entry_is_named_by_its_estimator_and_a_variant_by_its_cell():
    assert fig_labels.entry_label(_row("window30[estimator=lstm]", "lstm")) == "LSTM"
    assert fig_labels.entry_label(_row("window30[estimator=rocket]", "rocket")) == "MiniRocket"
    assert fig_labels.entry_label(_row("lstm_tuned", "lstm", params=TUNED)) == "LSTM tuned"
    # A variant in a grid over estimators is named by its cell, never as the plain estimator.
    assert fig_labels.entry_label(_row("tuned[estimator=lstm]", "lstm", params=TUNED)) == "LSTM tuned"
    assert fig_labels.entry_label(_row("shared", "lstm")) == "LSTM"  # as the ranking table names it


def _compare_rows():
    """A compare-like suite: four estimators at window 30 (LSTM trained two ways), a sweep of two."""
    return [
        _row("window30[estimator=lstm]", "lstm", slope=0.17, compliance=0.15),
        _row("window30[estimator=mean]", "mean", slope=0.99, compliance=0.98),
        _row("window30[estimator=gru]", "gru", slope=0.16, compliance=0.17),
        _row("window30[estimator=ekf]", "ekf", slope=0.33, compliance=0.66),
        _row("lstm_tuned", "lstm", slope=0.12, compliance=0.13, params=TUNED),
        _row("windows[window=7,estimator=lstm]", "lstm", window=7, slope=0.25, compliance=0.22),
        _row("windows[window=7,estimator=ekf]", "ekf", window=7, slope=0.79, compliance=1.13),
        _row("windows[window=7,estimator=mean]", "mean", window=7, slope=0.99, compliance=0.98),
        replace(_row("windows[window=7,estimator=gru]", "gru", window=7), status="failed", errors={}),
    ]


def test_entries_keep_the_ranking_s_order_and_both_cells_of_one_estimator():
    window, entries = fig_labels.ranked_entries(_compare_rows())
    assert window == 30
    assert [fig_labels.entry_label(r) for r in entries] == ["LSTM tuned", "LSTM", "GRU", "EKF", "mean label"]
    # Exactly the ranking table's rows, so a figure and the table never name different cells.
    table = ranking.comparable(_compare_rows())
    assert [r.cell for r in entries] == [r.cell for r in ranking.ranked(table, 30)]


def test_no_ranking_means_every_finished_cell_titled_in_the_suite_s_order():
    rows = [_row("shared", "lstm"), _row("window[window=15]", "lstm", window=15), _row("half_width", "lstm", width=64)]
    assert fig_labels.ranked_entries(rows) == (None, [])
    assert [label for label, _ in fig_labels.boundary_lines(rows)] == ["shared", "window 15", "half width"]
    assert [label for label, _ in fig_labels.online_lines(rows)] == ["LSTM"]  # the comparable cell at window 30


def test_the_window_sweep_has_one_line_per_estimator_in_rank_order():
    lines = fig_labels.sweep_lines(_compare_rows())
    assert [label for label, _ in lines] == ["LSTM", "EKF", "mean label"]  # GRU's window 7 failed
    lstm = dict(lines)["LSTM"]
    assert sorted(lstm) == [7, 30] and lstm[30].cell == "window30[estimator=lstm]"  # the grid's, not lstm_tuned
    thesis_like = [_row("shared", "lstm"), _row("window[window=7]", "lstm", window=7)]
    assert [(label, sorted(w)) for label, w in fig_labels.sweep_lines(thesis_like)] == [("LSTM", [7, 30])]


def test_a_few_outliers_do_not_stretch_the_histograms_shared_range():
    rng = np.random.default_rng(0)
    core = [rng.normal(scale=0.2, size=2000), rng.normal(scale=0.3, size=2000)]
    with_outliers = [core[0], np.concatenate([core[1], [40.0, -35.0, 50.0]])]
    lo, hi = fig_scales.central_range(with_outliers)
    assert lo == -hi and 0.5 < hi < 1.2  # about the pooled 0.5 %-99.5 % quantiles, not the outliers' 50
    assert fig_scales.count_outside(with_outliers[1], (lo, hi)) >= 3
    assert fig_scales.central_range(core) == pytest.approx((lo, hi), rel=0.05)
    assert fig_scales.central_range([np.array([0.0, np.nan])]) == (-1.0, 1.0)


def test_an_axis_limited_above_the_rest_leaves_the_far_entries_above():
    top = fig_scales.limited_top([0.25, 0.28, 0.3, 0.99, 1.18])
    assert 0.3 < top < 0.5
    assert fig_scales.limited_top([0.2, 0.25, 0.3]) == pytest.approx(0.3 * fig_scales.HEADROOM)


def test_epoch_ticks_are_whole_numbers():
    ax = Figure().subplots()
    ax.plot([1, 2, 3], [0.5, 0.4, 0.45])
    assert any(t != int(t) for t in ax.get_xticks())  # matplotlib alone would tick halves of an epoch
    fig_scales.integer_ticks(ax)
    assert all(t == int(t) for t in ax.get_xticks())


def _document(curves, selected=0):
    trials = [{"best_val_loss": min(c) if c else 0.5, "history": {"val_loss": c} if c else {}} for c in curves]
    return {"trials": trials, "selected_trial": selected}


def test_minima_go_in_the_legend_not_on_top_of_each_other():
    ax = Figure().subplots()
    fig_validation.validation_curves(ax, _document([[0.9, 0.5, 0.6], [0.8, 0.7, 0.4]], selected=1), "LSTM")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["trial 1: min 0.5000 at epoch 2", "trial 2: min 0.4000 at epoch 3 (selected)"]
    assert not ax.texts  # no value printed at a minimum


def test_only_cells_that_train_in_epochs_get_validation_panels():
    assert fig_validation.trains_in_epochs(_document([[0.3, 0.2]]))
    assert not fig_validation.trains_in_epochs(_document([[], []]))
    assert not fig_validation.trains_in_epochs({"trials": []})


def _frame(sigma, n=300, seed=0):
    rng = np.random.default_rng(seed)
    columns = {"episode": np.repeat(np.arange(3), n // 3), "t": np.tile(np.arange(n // 3) / 30, 3)}
    columns["boundary_dist"] = rng.uniform(-2, 2, size=n)
    for target in TARGETS:
        truth = rng.normal(size=n)
        columns[f"{target}_true"] = truth
        columns[f"{target}_pred"] = truth + sigma * rng.normal(size=n)
    return pd.DataFrame(columns)


def test_suite_figures_write_the_files_the_report_embeds(tmp_path):
    rows = [r for r in _compare_rows() if r.ok]
    curves = {"lstm": [[0.4, 0.2, 0.3]], "gru": [[0.5, 0.3]]}
    docs = {
        r.cell: CellDocument(_document(curves.get(str(r.estimator), [[]])), _frame(r.errors["slope"].std, seed=k))
        for k, r in enumerate(rows)
    }
    boundary = aggregate.boundary_series(fig_labels.boundary_lines(rows), docs)
    drawn = figures.suite_figures(tmp_path, rows, docs, boundary)
    names = [p.name for p, _ in drawn]
    assert names == [
        "sigma_per_estimator.png",
        "histograms_slope.png",
        "histograms_compliance.png",
        "sigma_vs_window.png",
        "error_vs_boundary.png",
        "validation_curves.png",
    ]
    assert all(p.is_file() and p.stat().st_size > 0 for p, _ in drawn)
    captions = dict((p.name, c) for p, c in drawn)
    assert "Fitted without epochs, so not drawn: EKF, mean label." in captions["validation_curves.png"]
    page = render.markdown(render.Document(title="t", figures=drawn))
    assert all(f"](figures/{name})" in page for name in names)


def test_a_baseline_far_behind_the_best_is_left_out_of_a_shared_range():
    assert fig_scales.near_the_best([0.17, 0.16, 0.27, 0.28, 0.33, 0.99]) == [True] * 5 + [False]
    assert fig_scales.near_the_best([0.17, 0.18, 0.2]) == [True] * 3
    assert fig_scales.near_the_best([float("nan"), 0.2]) == [False, True]


def test_histogram_panels_share_one_x_range_in_rank_order_and_say_what_falls_outside():
    _, entries = fig_labels.ranked_entries(_compare_rows())
    docs = {r.cell: CellDocument({}, _frame(r.errors["slope"].std, seed=k)) for k, r in enumerate(entries)}
    docs[entries[0].cell].predictions.loc[0, "slope_pred"] = 1e3  # one wild estimate
    panels = [(fig_labels.entry_label(r), r) for r in entries]
    fig = fig_histograms.histogram_panels("slope", panels, docs, "window 30")
    drawn = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title().split("\n")[0] for ax in drawn] == ["LSTM tuned", "LSTM", "GRU", "EKF", "mean label"]
    assert len({ax.get_xlim() for ax in drawn}) == 1
    lo, hi = drawn[0].get_xlim()
    assert hi < 1.0  # neither the wild estimate nor the mean label's spread (about 2 pooled in) sets it
    assert drawn[0].get_xlabel() == "" and drawn[-1].get_xlabel() == fig_histograms.ERROR_AXIS
    assert "outside" in drawn[0].texts[0].get_text() and "but mean label" in fig.get_suptitle()


def test_the_thesis_s_published_sigma_is_drawn_beside_its_experiments_unless_a_smoke_test(tmp_path):
    rows = [_row("shared", "lstm"), _row("window[window=7]", "lstm", window=7), _row("half_width", "lstm", width=64)]
    docs = {r.cell: CellDocument(_document([[0.3, 0.2]]), _frame(0.2, seed=k)) for k, r in enumerate(rows)}

    def caption(with_thesis):
        drawn = figures.suite_figures(tmp_path / str(with_thesis), rows, docs, {}, with_thesis=with_thesis)
        return dict((p.name, c) for p, c in drawn)["sigma_vs_window.png"]

    assert "Dashed: the thesis's own σ at the windows of its experiments (Figs. 5.8, 5.3)." in caption(True)
    assert "thesis" not in caption(False) and "best first" not in caption(False)


def test_the_sweep_puts_far_entries_above_a_break_and_keeps_the_legend_in_rank_order():
    lines = fig_labels.sweep_lines(_compare_rows())
    fig = fig_sweep.sweep_panels(lines, fig_labels.entry_colours([label for label, _ in lines]))
    assert len(fig.axes) == 4  # each target: a lower band, and an upper one for EKF and the mean label
    for upper, lower in zip(fig.axes[1::2], fig.axes[0::2]):
        assert upper.get_ylim()[0] == lower.get_ylim()[1] < 0.5 < upper.get_ylim()[1]
        assert lower.get_ylabel() == fig_sweep.SIGMA_AXIS
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["LSTM", "EKF", "mean label"]
    near = [(label, w) for label, w in lines if label == "LSTM"]
    assert len(fig_sweep.sweep_panels(near, {}).axes) == 2  # nothing far above: one band a target


@pytest.mark.parametrize("targets", [["slope"], ["slope", "compliance"]])
def test_a_run_s_figures_plot_one_walk_in_seconds_with_titles_inside_the_figure(tmp_path, monkeypatch, targets):
    drawn = {}
    save = fig_scales.save
    monkeypatch.setattr(
        fig_scales, "save", lambda fig, path, dpi=100: drawn.setdefault(path.name, fig) and save(fig, path, dpi)
    )
    n = 40
    frame = pd.DataFrame({"episode": [7] * 30 + [9] * 10, "t": np.r_[np.arange(30) * 1.1 + 1.0, np.arange(10) * 1.1]})
    for target in targets:
        frame[f"{target}_true"], frame[f"{target}_pred"] = np.zeros(n), np.linspace(-1, 1, n)
    doc = {
        "spec": {"estimator": "lstm", "window": 30},
        "trials": [{"best_val_loss": 0.5, "history": {"val_loss": [0.9, 0.5]}}],
        "test": {t: {"mean": 0.0, "std": 0.6, "std_phys": 1.4} for t in targets},
    }
    figures.run_figures(tmp_path, doc, frame, targets)
    predictions = drawn["test_predictions.png"].axes[len(targets) - 1]  # the last target's panel
    assert predictions.get_xlabel().startswith("t (s) in the walk")
    (estimate,) = [line for line in predictions.get_lines() if line.get_label() == "estimate"]
    assert np.array_equal(estimate.get_xdata(), frame["t"][:30])  # walk 7's windows only, at their times
    for fig in drawn.values():
        renderer = fig._get_renderer()
        box = fig._suptitle.get_window_extent(renderer) if fig._suptitle else None
        margin = 0.02 * fig.bbox.width  # a title that touches the edge reads as cut off
        assert box is None or (box.x0 >= margin and box.x1 <= fig.bbox.width - margin), fig._suptitle.get_text()
