"""Ranking estimators: the comparable cells, the paired bootstrap, the computed findings."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from walkbench.report import ranking
from walkbench.report.aggregate import CellRow, TargetErrors
from walkbench.simulation.vocabulary import TARGETS


def _row(estimator, window=30, slope=0.1, compliance=0.1, features="all", width=128):
    def target(sigma):
        return TargetErrors(mean=0.0, std=sigma, std_ci=(sigma, sigma), std_phys=sigma * 2.4)

    return CellRow(
        cell=f"{estimator}@{window}",
        status="ok",
        estimator=estimator,
        window=window,
        width=width,
        features=features,
        targets="both",
        val_min=0.1,
        val_trials=(0.1,),
        errors={"slope": target(slope), "compliance": target(compliance)},
    )


def _frame(sigmas, n=800, seed=0, noise=None):
    rng = np.random.default_rng(seed)
    truth = rng.normal(size=(n, 2))
    noise = rng.normal(size=(n, 2)) if noise is None else noise
    columns = {"episode": np.repeat(np.arange(n // 100), 100), "t": np.tile(np.arange(100) / 30, n // 100)}
    for k, target in enumerate(TARGETS):
        columns[f"{target}_true"] = truth[:, k]
        columns[f"{target}_pred"] = truth[:, k] + sigmas[k] * noise[:, k]
    return pd.DataFrame(columns)


def test_only_cells_that_differ_in_estimator_and_window_are_compared():
    rows = [
        _row("lstm"),
        _row("gru"),
        _row("lstm", window=7),
        _row("lstm", features="state"),
        _row("lstm", width=64),
        replace(_row("mlp"), status="failed"),
    ]
    table = ranking.comparable(rows)
    assert {e: sorted(w) for e, w in table.items()} == {"lstm": [7, 30], "gru": [30]}
    assert ranking.ranking_window(table) == 30
    assert ranking.ranking_window({"lstm": table["lstm"]}) is None


def test_ranking_sorts_by_mean_sigma():
    rows = [
        _row("a", slope=0.3, compliance=0.1),
        _row("b", slope=0.1, compliance=0.2),
        _row("c", slope=0.5, compliance=0.5),
    ]
    assert [r.estimator for r in ranking.ranked(ranking.comparable(rows), 30)] == ["b", "a", "c"]


def test_paired_difference_separates_a_better_estimator_and_not_an_equal_one():
    better, worse = _frame((0.2, 0.2)), _frame((0.3, 0.3), noise=None, seed=0)
    d = ranking.paired_sigma_difference(better, worse, "slope")
    assert d["n"] == 800 and d["hi"] < 0 and d["lo"] < d["diff"] < d["hi"]
    assert d["diff"] == pytest.approx(
        better.eval("slope_pred - slope_true").std(ddof=0) - worse.eval("slope_pred - slope_true").std(ddof=0)
    )
    noise = np.random.default_rng(9).normal(size=(800, 2))
    shuffled = noise[np.random.default_rng(3).permutation(800)]  # the same errors on other windows: equal σ
    same = ranking.paired_sigma_difference(_frame((0.2, 0.2), noise=noise), _frame((0.2, 0.2), noise=shuffled), "slope")
    assert same["diff"] == pytest.approx(0.0, abs=1e-12) and same["lo"] < 0 < same["hi"]


def test_paired_difference_uses_only_the_windows_both_were_scored_on():
    a, b = _frame((0.2, 0.2)), _frame((0.3, 0.3))
    d = ranking.paired_sigma_difference(a, b.iloc[:500], "compliance")
    assert d["n"] == 500


def test_findings_are_computed_from_the_numbers():
    rows = [
        _row("lstm", slope=0.17, compliance=0.15),
        _row("mlp", slope=0.26, compliance=0.26),
        _row("mean", slope=1.0, compliance=1.0),
        _row("lstm", window=7, slope=0.25, compliance=0.22),
        _row("lstm", window=3, slope=0.32, compliance=0.27),
    ]
    frames = {
        "lstm@30": _frame((0.17, 0.15)),
        "mlp@30": _frame((0.26, 0.26), seed=1),
        "mean@30": _frame((1.0, 1.0), seed=2),
    }
    text = " ".join(ranking.findings(ranking.comparable(rows), frames))
    assert "Best on slope at window 30: lstm (σ 0.170" in text
    assert "lstm vs mlp on slope" in text and "lstm is better" in text
    assert "A recurrent net beats the windowed feed-forward net on both targets: holds" in text
    assert "Every estimator beats the mean-label baseline on both targets: holds." in text
    assert "Longer windows help lstm: slope holds (3: 0.320, 7: 0.250, 30: 0.170)" in text
    rows[1] = _row("mlp", slope=0.10, compliance=1.2)
    frames["mlp@30"] = _frame((0.10, 1.2), seed=1)
    text = " ".join(ranking.findings(ranking.comparable(rows), frames))
    assert "feed-forward net on both targets: does not hold" in text
    assert "mean-label baseline on both targets: does not hold (at or above its σ on a target: mlp)" in text


def test_a_cell_with_its_own_hyperparameters_is_an_entry_of_its_own():
    tuned = replace(_row("lstm", slope=0.05, compliance=0.05), cell="lstm_tuned", params='{"optimizer": "adamw"}')
    rows = [_row("lstm"), tuned, _row("gru", slope=0.2, compliance=0.2)]
    table = ranking.comparable(rows)
    assert sorted(table) == ["gru", "lstm", "lstm_tuned"]
    assert [r.entry for r in ranking.ranked(table, 30)] == ["lstm_tuned", "lstm", "gru"]
    # A cell that sets only another first seed is an entry of its own too; at the default seed it is not.
    again = replace(_row("lstm", slope=0.06, compliance=0.06), cell="lstm_seed1", seed=1)
    assert sorted(ranking.comparable([*rows, again])) == ["gru", "lstm", "lstm_seed1", "lstm_tuned"]
    assert replace(again, seed=0).entry == replace(again, seed=None).entry == "lstm"


def test_a_variant_is_compared_with_its_own_estimator_on_paired_windows():
    lstm = _row("lstm")
    tuned = replace(_row("lstm"), cell="lstm_tuned", params='{"schedule": "cosine"}')
    gru = _row("gru")
    predictions = {lstm.cell: _frame((0.3, 0.3)), tuned.cell: _frame((0.2, 0.3)), gru.cell: _frame((0.1, 0.1))}
    differences = ranking.variant_differences([tuned, lstm, gru], predictions)
    assert [(d["a"], d["b"], d["target"]) for d in differences] == [
        ("lstm_tuned", "lstm", "slope"),
        ("lstm_tuned", "lstm", "compliance"),
    ]
    slope, compliance = differences
    assert slope["hi"] < 0  # the tuned one is better on slope, on the same windows
    assert compliance["diff"] == pytest.approx(0.0, abs=1e-12)
    sentences = ranking.findings(ranking.comparable([tuned, lstm, gru]), predictions)
    assert any(s.startswith("lstm_tuned vs lstm on slope") and "lstm_tuned is better" in s for s in sentences)
    assert any(s.startswith("lstm_tuned vs lstm on compliance") and "not separable" in s for s in sentences)
    # Ranked next to each other, the pair is the neighbours' comparison too: said once, not twice.
    assert sum(s.startswith("lstm_tuned vs lstm on slope") for s in sentences) == 1
    # Ranked apart (the GRU between them), the variant's own comparison is the only one made.
    tuned, gru = (
        replace(tuned, errors=_row("lstm", slope=0.05, compliance=0.05).errors),
        replace(gru, errors=_row("gru", slope=0.08, compliance=0.08).errors),
    )
    table = ranking.comparable([lstm, tuned, gru])
    assert [r.entry for r in ranking.ranked(table, 30)] == ["lstm_tuned", "gru", "lstm"]
    apart = ranking.findings(table, predictions)
    assert [s.split(":")[0] for s in apart if s.startswith("lstm_tuned vs lstm")] == [
        "lstm_tuned vs lstm on slope",
        "lstm_tuned vs lstm on compliance",
    ]


def test_the_thesis_s_sigma_is_beaten_only_on_both_targets():
    from walkbench.report.thesis import below_thesis_findings

    rows = [_row("lstm", slope=0.10, compliance=0.10), _row("gru", slope=0.08, compliance=0.12)]
    (sentence,) = below_thesis_findings(rows)
    assert sentence.startswith("No estimator is below the thesis's σ (0.084 / 0.113)")
    assert "slope 0.080 (gru)" in sentence and "compliance 0.100 (lstm)" in sentence
    (sentence,) = below_thesis_findings([*rows, _row("tcn", slope=0.08, compliance=0.11)])
    assert sentence.startswith("Below the thesis's σ") and "tcn (0.080 / 0.110)" in sentence
    assert below_thesis_findings([_row("lstm", window=7)]) == []


def test_the_thesis_s_window_ablation_leaves_a_cell_with_its_own_protocol_out():
    from walkbench.report.thesis import ablation

    tuned = replace(_row("lstm"), cell="lstm_tuned", params='{"schedule": "cosine"}')
    rows = [_row("lstm"), _row("lstm", window=7), tuned]
    assert [r.cell for r in ablation(rows, "window")] == ["lstm@30", "lstm@7"]
