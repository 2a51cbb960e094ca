"""Shifts: their declaration in a suite, what they do to test windows, and the robustness matrix."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from walkbench.check import make_data
from walkbench.harness import suite as suite_module
from walkbench.harness.shift import Shift, apply_sensors, parse_shifts, terrain_config
from walkbench.report import augmentation, robustness
from walkbench.simulation.dataset import make_config, split_sizes
from walkbench.simulation.errors import ConfigError

HERE = Path("suite.toml")


def test_the_shipped_robustness_suite_declares_terrain_and_sensor_shifts():
    suite = suite_module.load("robustness")
    names = [s.name for s in suite.shifts]
    assert names[:2] == ["steep", "soft"] and len(names) == 7
    steep, soft = suite.shifts[:2]
    assert steep.terrain and steep.slope_max == 8.0 and not steep.sensors
    assert soft.stiffness == (500.0, 1000.0)
    assert [s.describe() for s in suite.shifts[2:4]] == ["state noise 2 %", "state noise 10 %"]
    assert suite.shifts[-1].dead == "r" and not suite.shifts[-1].terrain
    assert {c.spec.trials for c in suite.cells} == {1} and len(suite.cells) == 22
    robust = {c.name: c.spec for c in suite.cells if c.name.endswith("_robust")}
    assert sorted(robust) == ["gru_robust", "lstm_robust", "mlp_robust", "tcn_robust"]
    augmented = {"aug_dropout": 0.05, "dropout": 0.0, "sigma_novelty": True}
    assert all(s.params == augmented for s in robust.values())
    # Each robust network has its twin trained alike but for the augmentation, and the thesis's network.
    from walkbench.report.aggregate import CellRow

    rows = [
        CellRow(cell=c.name, status="ok", estimator=c.spec.estimator, window=c.spec.window,
                features=c.spec.features, targets=c.spec.targets, params=json.dumps(c.spec.params, sort_keys=True),
                seed=c.spec.seed)
        for c in suite.cells
    ]  # fmt: skip
    found = augmentation.pairs(rows, [str(r.entry) for r in rows])
    assert sorted(found) == sorted(
        [(f"{n}_dropout0", f"{n}_robust", "") for n in ("lstm", "gru", "mlp", "tcn")]
        + [(n, f"{n}_robust", "dropout 0.0") for n in ("lstm", "gru", "mlp", "tcn")]
        + [(f"gru_dropout0_seed{s}", f"gru_robust_seed{s}", "") for s in (1, 2)]
    )
    seeds = {c.name: c.spec.seed for c in suite.cells if c.name.startswith("gru_")}
    assert seeds == {"gru_robust": 0, "gru_dropout0": 0} | {f"gru_{k}_seed{s}": s for k in ("robust", "dropout0")
                                                            for s in (1, 2)}  # fmt: skip
    widened = next(c.spec for c in suite.cells if c.name == "lstm_novelty")
    assert widened.estimator == "lstm" and widened.params == {"sigma_novelty": True}
    tuned = [c for c in suite.cells if c.name.startswith("lstm_tuned")]
    assert len(tuned) == 1 and tuned[0].spec.estimator == "lstm" and tuned[0].spec.params["optimizer"] == "adamw"


@pytest.mark.parametrize(
    "table, needle",
    [
        ({"a": {}}, "changes nothing"),
        ({"a": {"noise": 0.1, "colour": 1}}, "unknown key 'colour'"),
        ({"a": {"noise": -0.1}}, "noise = -0.1"),
        ({"a": {"noise": True}}, "expected a number"),
        ({"a": {"slope_max": 50}}, "degrees in [0, 45)"),
        ({"a": {"stiffness": [900, 500]}}, "0 < lo <= hi"),
        ({"a": {"stiffness": 500}}, "expected [lo, hi]"),
        ({"a": {"noise": 0.1, "group": "legs"}}, "group = 'legs'"),
        ({"a": {"dead": "x"}}, "dead = 'x'"),
        ({"a": {"dead": "r", "seed": -1}}, "seed = -1"),
        ({"a": 3}, "must be a table"),
        ([1], "must be tables"),
    ],
)
def test_a_bad_shift_is_one_line_naming_the_file_and_the_key(table, needle):
    with pytest.raises(ConfigError, match="suite.toml") as caught:
        parse_shifts(HERE, table)
    assert needle in str(caught.value) and "\n" not in str(caught.value)


def test_a_terrain_shift_makes_as_many_test_walks_as_the_profile_on_other_ground():
    config = terrain_config(Shift("steep", slope_max=8.0), "paper")
    assert split_sizes(config) == {"train": 1, "val": 1, "test": split_sizes(make_config("paper"))["test"]}
    assert config.sim.terrain.slope_max == 8.0 and config.seconds == make_config("paper").seconds
    assert config.seed != make_config("paper").seed  # no walk repeats a training walk
    soft = terrain_config(Shift("soft", stiffness=(500.0, 1000.0)), "quick")
    assert soft.sim.terrain.stiffness == (500.0, 1000.0) and soft.sim.terrain.slope_max == 5.0


def test_sensor_noise_touches_only_its_group_at_its_level_and_is_the_same_every_time():
    _, val = make_data(window=5)
    test = val.evenly_spaced(50)
    noisy = apply_sensors(test, Shift("n", noise=0.1, group="forces"))
    groups = np.array([f["group"] for f in test.schema])
    change = noisy.features - test.features
    assert np.array_equal(noisy.ends, test.ends) and np.all(change[:, groups == "state"] == 0)
    assert abs(change[:, groups == "forces"].std() - 0.1) < 0.01
    again = apply_sensors(test, Shift("n", noise=0.1, group="forces"))
    other = apply_sensors(test, Shift("m", noise=0.1, group="forces"))
    assert np.array_equal(again.features, noisy.features) and not np.array_equal(other.features, noisy.features)
    assert apply_sensors(test, Shift("t", slope_max=8.0)) is test  # a terrain shift leaves the sensors alone


def test_a_dead_force_sensor_reads_zero_newtons_on_its_foot_only():
    _, val = make_data(window=5)
    dead = apply_sensors(val, Shift("d", dead="l"))
    names = val.feature_names
    left = [i for i, n in enumerate(names) if n.startswith("l_foot_force")]
    others = [i for i in range(len(names)) if i not in left]
    physical = dead.features[:, left] * val.feature_std[left] + val.feature_mean[left]
    assert left and np.allclose(physical, 0.0, atol=1e-3)
    assert np.array_equal(dead.features[:, others], val.features[:, others])


def test_a_shift_on_features_the_model_does_not_read_is_refused():
    _, val = make_data(window=5, features="state")
    with pytest.raises(ConfigError, match="no force feature"):
        apply_sensors(val, Shift("d", dead="r"))
    with pytest.raises(ConfigError, match="no forces feature"):
        apply_sensors(val, Shift("n", noise=0.1, group="forces"))


def test_a_ratio_interval_is_paired_for_the_same_windows_and_holds_the_true_ratio():
    rng = np.random.default_rng(0)
    base = rng.standard_normal(2000)
    scaled = robustness.ratio_interval(1.5 * base, base, paired=True)
    assert scaled.ratio == pytest.approx(1.5) and scaled.lo == pytest.approx(1.5) and scaled.hi == pytest.approx(1.5)
    other = robustness.ratio_interval(1.5 * rng.standard_normal(2000), base, paired=False)
    assert other.lo < 1.5 < other.hi and other.hi - other.lo > 0.05
    biased = robustness.ratio_interval(base + 2.0, base, paired=True)
    assert biased.ratio == pytest.approx(1.0) and biased.rmse_ratio > 2  # a bias σ leaves out


def test_the_interval_resamples_whole_walks_and_needs_five_of_them():
    """Walks whose errors differ in level: resampling walks, not windows, widens the interval."""
    rng = np.random.default_rng(1)
    walks = np.repeat(np.arange(10), 200)
    level = rng.uniform(0.5, 2.0, size=10)[walks]
    base = rng.standard_normal(2000) * level
    shifted = rng.standard_normal(2000) * level * 1.3
    by_window = robustness.ratio_interval(shifted, base, paired=False)
    by_walk = robustness.ratio_interval(shifted, base, paired=False, walks_shifted=walks, walks_base=walks)
    assert by_walk.ratio == by_window.ratio and by_walk.lo <= 1.3 <= by_walk.hi
    assert by_walk.hi - by_walk.lo > by_window.hi - by_window.lo
    few = robustness.ratio_interval(shifted, base, paired=True, walks_shifted=walks % 4, walks_base=walks % 4)
    assert np.isfinite(few.ratio) and np.isnan(few.lo) and np.isnan(few.hi)


def test_the_findings_rank_sensor_shifts_by_sigma_and_terrain_shifts_by_rmse():
    r = robustness.Ratio
    m = robustness.Matrix(
        entries=["lstm", "svm", "mean"],
        shifts=[("noise", "forces noise 10 %", False), ("soft", "stiffness 500–1000 N/m", True)],
        ratios={  # ratio, interval, RMSE ratio, then RMSE under the shift and in distribution
            ("lstm", "noise", "slope"): r(1.02, 0.99, 1.05, 1.1, 0.11, 0.1),
            ("lstm", "noise", "compliance"): r(1.05, 0.98, 1.1, 1.1, 0.11, 0.1),
            ("svm", "noise", "slope"): r(1.8, 1.6, 2.0, 1.9, 0.76, 0.4),
            ("svm", "noise", "compliance"): r(1.9, 1.7, 2.1, 2.0, 0.8, 0.4),
            ("mean", "noise", "slope"): r(1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
            ("mean", "noise", "compliance"): r(1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
            ("lstm", "soft", "slope"): r(0.5, 0.4, 0.6, 3.0, 0.3, 0.1),  # a smaller σ, a large bias
            ("lstm", "soft", "compliance"): r(0.5, 0.4, 0.6, 3.0, 0.3, 0.1),
            ("svm", "soft", "slope"): r(0.9, 0.8, 1.0, 1.2, 0.48, 0.4),
            ("svm", "soft", "compliance"): r(0.9, 0.8, 1.0, 1.2, 0.48, 0.4),
            ("mean", "soft", "slope"): r(0.2, 0.2, 0.2, 0.4, 0.4, 1.0),  # reads no sensor: ranked by RMSE alone
            ("mean", "soft", "compliance"): r(0.2, 0.2, 0.2, 0.4, 0.4, 1.0),
        },
        blind={"mean"},
    )
    found = robustness.findings(m)
    assert found[0].startswith("forces noise 10 %: lstm degrades least (σ slope ×1.02, compliance ×1.05), svm most")
    assert found[0].endswith(
        "no worse within the interval on either target: lstm; "
        "the lowest RMSE under it: lstm (slope 0.110, compliance 0.110)."
    )
    # svm degrades least on soft ground, but the LSTM stays the more accurate there.
    assert found[1].startswith("stiffness 500–1000 N/m: svm degrades least (RMSE slope ×1.20")
    assert found[1].endswith("the lowest RMSE under it: lstm (slope 0.300, compliance 0.300).")
    assert found[2] == "Left out of the comparisons of degradation, as they read no sensor: mean."
    header, body = robustness.ratio_table(m)
    assert header[1] == "noise: slope σ ×" and body[0][1] == "1.02 [0.99, 1.05]"
    # Ratios without their RMSEs (none finite): the degradation sentences alone, no lowest-RMSE clause.
    bare = {k: robustness.Ratio(v.ratio, v.lo, v.hi, v.rmse_ratio) for k, v in m.ratios.items()}
    alone = robustness.findings(dataclasses.replace(m, ratios=bare))
    assert alone[0].endswith("no worse within the interval on either target: lstm.") and "lowest RMSE" not in alone[1]
    header, body = robustness.absolute_table(m)
    assert header[1:4] == ["in distribution: slope RMSE", "in distribution: compliance RMSE", "noise: slope RMSE"]
    assert body[1][1:4] == ["0.400", "0.400", "0.760"] and body[2][-1] == "0.400"


def _run_shift_suite(tmp_path, tiny_dataset, text: str, lines: list) -> tuple[Path, pd.DataFrame]:
    """Write the suite ``text``, run it on the tiny dataset (log into ``lines``): its folder and shifts table."""
    from walkbench.harness.shift_runner import SHIFTS_TABLE
    from walkbench.harness.suite_runner import run_suite

    suite_file = tmp_path / "shifted.toml"
    suite_file.write_text(text)
    folder = run_suite(str(suite_file), profile="quick", data=str(tiny_dataset), out=tmp_path / "s", log=lines.append)
    return folder, pd.read_parquet(folder / SHIFTS_TABLE)


def test_a_suite_with_a_shift_writes_the_matrix_and_its_report(tmp_path, tiny_dataset):
    """End to end on the tiny dataset: two estimators, a sensor shift; a rerun reuses the tests."""
    from walkbench.report.report import write_report

    suite_text = (
        'name = "shifted"\nwindow = 5\ntrials = 1\n'
        '[cells.mlp]\nestimator = "mlp"\nwidth = 8\nepochs = 1\nparam.batches_per_epoch = 4\n'
        '[cells.mean]\nestimator = "mean"\n'
        '[shifts.forces]\nnoise = 0.5\ngroup = "forces"\n'
    )
    lines: list[str] = []
    folder, table = _run_shift_suite(tmp_path, tiny_dataset, suite_text, lines)
    assert set(table["estimator"]) == {"mlp", "mean"} and set(table["shift"]) == {"forces"}
    std = table[(table.metric == "std") & (table.target == "slope")].set_index("estimator")["value"]
    assert std["mlp"] > 0 and "1 shift(s) x 2 cell(s): 2 tested, 0 reused" in lines[-1]
    _run_shift_suite(tmp_path, tiny_dataset, suite_text, lines)
    assert "2 tested" not in lines[-1] and "0 tested, 2 reused" in lines[-1]
    md, _ = write_report(folder)
    text = md.read_text()
    assert "## Robustness: σ under each shift" in text and (folder / "figures" / "robustness.png").is_file()
    # The MLP's calibrated σ is scored under the shift too; the mean baseline's fixed σ in distribution.
    coverage = text[text.index("## Robustness: does the predictive σ still cover?") :]
    line = next(row for row in coverage.splitlines() if row.startswith("| mlp |"))
    assert len([c for c in line.split("|") if "/" in c]) == 4  # slope and compliance, in distribution and shifted
    # ... and drawn: the coverage map beside the σ heat map, its caption in the report.
    assert (folder / "figures" / "robustness_coverage.png").is_file() and "promised 0.95" in text
    # A shifted test walkbench deleted nothing of is tested again once its files are gone; a changed
    # one is the user's now, and refused before any work.
    damaged = next((folder / "cells").glob("*/shifts/*.parquet"))
    damaged.write_bytes(b"not a parquet")
    with pytest.raises(ConfigError, match="shifts/.*not written by walkbench"):
        _run_shift_suite(tmp_path, tiny_dataset, suite_text, lines)
    assert damaged.read_bytes() == b"not a parquet"
    damaged.unlink()
    _run_shift_suite(tmp_path, tiny_dataset, suite_text, lines)
    assert "1 tested, 1 reused" in lines[-1] and pd.read_parquet(damaged).shape[0] > 0


def test_a_shift_a_cell_cannot_take_is_recorded_with_its_reason_and_the_rest_go_on(tmp_path, tiny_dataset):
    text = (
        'name = "state"\nwindow = 5\ntrials = 1\nestimator = "mean"\n'
        '[cells.all]\n[cells.state]\nfeatures = "state"\n'
        '[shifts.dead]\ndead = "r"\n'
    )
    lines: list[str] = []
    _, table = _run_shift_suite(tmp_path, tiny_dataset, text, lines)
    failed = table[table["note"] != ""]
    assert list(failed["cell"]) == ["state"] and "no force feature of the r foot" in failed["note"].iloc[0]
    assert set(table[table["note"] == ""]["cell"]) == {"all"} and "1 failed" in lines[-1]


def test_ground_no_walk_can_be_made_on_is_refused_before_any_training(tmp_path, tiny_dataset):
    from walkbench.harness.suite_runner import run_suite

    suite_file = tmp_path / "hard.toml"
    suite_file.write_text('name = "hard"\nestimator = "mean"\n[shifts.hard]\nslope_max = 8.0\n')
    with pytest.raises(ConfigError, match="hard"):
        parse_shifts(HERE, {"hard": {"stiffness": [500, 1e9]}})
    # A window no walk of the profile holds is refused by the suite's own checks, before training.
    suite_file.write_text('name = "hard"\nestimator = "mean"\nwindow = 100000\n[shifts.hard]\nslope_max = 8.0\n')
    with pytest.raises(ConfigError):
        run_suite(str(suite_file), profile="quick", out=tmp_path / "s")
    assert not (tmp_path / "s" / "cells").exists()


def test_two_cells_of_one_estimator_keep_their_own_rows_and_another_runs_cell_is_left_out(tmp_path):
    """The matrix names an entry by its cell where two cells share the estimator's name; a row of
    the table whose cell key is not the cell's in suite.json (an earlier run's) is not read."""
    import hashlib
    import json

    from walkbench.harness.shift_runner import SHIFTS_TABLE
    from walkbench.report.aggregate import CellDocument, CellRow, TargetErrors

    rng = np.random.default_rng(2)
    frame = pd.DataFrame({"episode": np.repeat(np.arange(6), 50), "slope_true": np.zeros(300)})
    rows, docs, table = [], {}, []
    for cell, key, scale in (("a", "k1", 1.0), ("b", "k2", 2.0), ("b", "old", 9.0)):
        shifted = frame.assign(slope_pred=rng.standard_normal(300) * scale * 1.5)
        place = tmp_path / "cells" / key / "shifts"
        place.mkdir(parents=True)
        shifted.to_parquet(place / "s.parquet", index=False)
        checksum = hashlib.sha256((place / "s.parquet").read_bytes()).hexdigest()
        (place / "s.json").write_text(json.dumps({"test": {}, "predictions_sha256": checksum}))
        table.append({"cell": cell, "cell_key": key, "key": "s", "shift": "n", "description": "noise",
                      "terrain": False, "target": "slope", "metric": "std", "value": 0.0, "note": ""})  # fmt: skip
        if key != "old":
            errors = {"slope": TargetErrors(mean=0.0, std=scale)}
            rows.append(CellRow(cell=cell, status="ok", estimator="lstm", window=30, errors=errors))
            docs[cell] = CellDocument({}, frame.assign(slope_pred=rng.standard_normal(300) * scale))
    pd.DataFrame(table).to_parquet(tmp_path / SHIFTS_TABLE, index=False)
    m = robustness.matrix(tmp_path, rows, docs, {"a": "k1", "b": "k2"})
    assert m.entries == ["a", "b"] and set(m.ratios) == {("a", "n", "slope"), ("b", "n", "slope")}
    assert m.labels == {"a": "a", "b": "b"} and set(m.named(rows)) == {"a", "b"}  # both cells' rows, by their names
    assert all(1.2 < r.ratio < 1.8 for r in m.ratios.values())  # not the old cell's 9-fold errors
    assert robustness.matrix(tmp_path / "none", rows, docs, {}) is None  # no table: no matrix


def test_an_augmented_network_is_set_beside_its_plain_one_under_every_sensor_shift():
    from walkbench.report.aggregate import CellRow, TargetErrors

    r = robustness.Ratio
    m = robustness.Matrix(
        entries=["lstm", "lstm_robust"],
        shifts=[("dead", "dead r-foot force sensor", False), ("soft", "stiffness 500–1000 N/m", True)],
        ratios={
            ("lstm", "dead", "slope"): r(4.0, 3.5, 4.5, 4.0),
            ("lstm_robust", "dead", "slope"): r(1.4, 1.2, 1.6, 1.4),
            ("lstm", "soft", "slope"): r(1.0, 0.9, 1.1, 2.0),
            ("lstm_robust", "soft", "slope"): r(1.0, 0.9, 1.1, 2.0),
        },
        blind=set(),
    )

    def row(cell, std, params="{}"):
        return CellRow(cell=cell, status="ok", estimator="lstm", params=params,
                       errors={"slope": TargetErrors(mean=0.0, std=std)})  # fmt: skip

    rows = [row("trained[estimator=lstm]", 0.20), row("lstm_robust", 0.21, '{"aug_dropout": 0.05}')]
    assert augmentation.augmentation_findings(m, rows) == [
        "lstm_robust against lstm, trained alike but for the augmentation (σ ratio to its own in-distribution "
        "σ): slope σ in distribution 0.200 → 0.210 (+5.0%); dead ×4.00 → ×1.40.",
        # Without the errors by walk there is no interval for the difference.
        "lstm_robust against lstm, trained alike but for the augmentation, on other ground (RMSE ratio, and the "
        "difference with its 95 % interval over the same walks): slope soft ×2.00 → ×2.00.",
    ]
    # A robust cell that also drops the network's dropout, beside its name's plain cell only: said so.
    rows[1] = row("lstm_robust", 0.21, '{"aug_dropout": 0.05, "dropout": 0.0}')
    assert augmentation.augmentation_findings(m, rows)[0].startswith(
        "lstm_robust against lstm, lstm_robust also setting dropout 0.0 (σ ratio"
    )


def test_an_augmented_network_is_paired_with_its_twin_trained_alike_and_with_the_plain_one_its_name_says():
    """The twin: the same spec and parameters but for augmentation's and the σ's (of several, the one
    with its σ). The cell its name says is set beside it too where that is another, with what differs."""
    from walkbench.report.aggregate import CellRow

    def row(cell, params="{}", estimator="lstm", window=30):
        return CellRow(cell=cell, status="ok", estimator=estimator, window=window, params=params)

    aug = '"aug_dropout": 0.05, "aug_noise": 0.02'
    rows = [
        row("trained[estimator=lstm]"),
        row("lstm_w10", '{"dropout": 0.0}', window=10),  # another window: no twin
        row("lstm_dropout0", '{"dropout": 0.0}'),
        row("lstm_novelty", '{"sigma_novelty": true}'),
        row("lstm_robust", f'{{{aug}, "dropout": 0.0, "sigma_novelty": true}}'),
        row("gru_robust", f'{{{aug}, "dropout": 0.0}}', estimator="gru"),  # no plain GRU: no pair
        row("lstm_aug", f'{{{aug}, "sigma_novelty": true}}'),
        row("lstm_aug_plain_sigma", f"{{{aug}}}"),
    ]
    entries = [str(r.entry) for r in rows]
    assert augmentation.pairs(rows, entries) == [
        ("lstm_dropout0", "lstm_robust", ""),
        ("lstm", "lstm_robust", "dropout 0.0"),
        ("lstm_novelty", "lstm_aug", ""),  # the twin with the same σ, of lstm and lstm_novelty
        ("lstm", "lstm_aug_plain_sigma", ""),
    ]
    assert augmentation.pairs(rows, [e for e in entries if e != "lstm_dropout0"])[:1] == [
        ("lstm", "lstm_robust", "dropout 0.0")
    ]
    rows[2] = row("lstm_dropout0", '{"dropout": 0.0, "clip": 1.0}')  # differs in another parameter
    named = augmentation.pairs(rows, entries)
    assert named[0] == ("lstm", "lstm_robust", "dropout 0.0")
    clipped = row("lstm", '{"clip": 1.0}')  # a cell named lstm that sets a parameter the robust one leaves
    assert augmentation.pairs([clipped, rows[4]], ["lstm", "lstm_robust"]) == [
        ("lstm", "lstm_robust", "dropout 0.0, clip at its default")
    ]
    # Two plain cells that share the entry lstm (a grid of windows), named by their cells in the matrix:
    # the twin is found by that name.
    grid = [row("trained[window=30]"), row("trained[window=10]", window=10), row("lstm_robust", f"{{{aug}}}")]
    labels = {"trained[window=30]": "trained[window=30]", "trained[window=10]": "trained[window=10]"}
    entries = ["trained[window=30]", "trained[window=10]", "lstm_robust"]
    assert augmentation.pairs(grid, entries, labels) == [("trained[window=30]", "lstm_robust", "")]
    assert augmentation.pairs(grid, entries) == []  # by entry alone, neither plain cell is among the entries


def _walk_errors(rng, scale_shifted, bias=0.0, walks=12, per_walk=40):
    ids = np.repeat(np.arange(walks), per_walk)
    shifted = rng.standard_normal(ids.size) * scale_shifted + bias
    base = rng.standard_normal(ids.size)
    return robustness.WalkErrors(
        robustness._moments(shifted, ids), robustness._moments(base, ids), np.arange(walks), np.arange(walks),
        paired=False,
    )  # fmt: skip


def test_the_gap_between_a_plain_and_an_augmented_network_is_bootstrapped_over_the_walks_both_saw():
    """The same errors for both: a difference of 0 inside its interval. The augmented network's
    errors on the other ground twice as large: a difference whose interval lies above 0. Walks that
    differ between the two, or too few of them: no gap at all."""
    from walkbench.report.aggregate import CellRow, TargetErrors

    rng = np.random.default_rng(5)
    same = _walk_errors(rng, 2.0)
    r = robustness.Ratio
    shifts = [("soft", "stiffness 500–1000 N/m", True)]
    m = robustness.Matrix(
        entries=["lstm", "lstm_robust"], shifts=shifts, ratios={}, blind=set(),
        walks={("lstm", "soft", "slope"): same, ("lstm_robust", "soft", "slope"): same},
    )  # fmt: skip
    gap = augmentation.ratio_gap(m, "lstm", "lstm_robust", "soft", "slope", rmse=True)
    assert gap.difference == 0.0 and gap.lo <= 0.0 <= gap.hi
    worse = dataclasses.replace(same, shifted=same.shifted * np.array([1.0, 2.0, 4.0]))  # errors ×2
    m = dataclasses.replace(m, walks={("lstm", "soft", "slope"): same, ("lstm_robust", "soft", "slope"): worse})
    gap = augmentation.ratio_gap(m, "lstm", "lstm_robust", "soft", "slope", rmse=True)
    plain_ratio = np.sqrt(same.shifted[:, 2].sum() / same.base[:, 2].sum())
    assert np.isclose(gap.difference, plain_ratio) and 0.0 < gap.lo < gap.difference < gap.hi
    nan = float("nan")
    ratios = {
        ("lstm", "soft", "slope"): r(2.0, nan, nan, plain_ratio),
        ("lstm_robust", "soft", "slope"): r(4.0, nan, nan, 2 * plain_ratio),
    }
    rows = [
        CellRow(cell=c, status="ok", estimator="lstm", params=p, errors={"slope": TargetErrors(mean=0.0, std=1.0)})
        for c, p in (("trained[estimator=lstm]", "{}"), ("lstm_robust", '{"aug_dropout": 0.05}'))
    ]
    found = augmentation.augmentation_findings(dataclasses.replace(m, ratios=ratios), rows)
    assert found[-1].endswith(f"slope soft ×{plain_ratio:.2f} → ×{2 * plain_ratio:.2f} ({gap.difference:+.2f} "
                              f"[{gap.lo:+.2f}, {gap.hi:+.2f}]).")  # fmt: skip
    other = dataclasses.replace(worse, base_walks=worse.base_walks + 100)
    m = dataclasses.replace(m, walks={("lstm", "soft", "slope"): same, ("lstm_robust", "soft", "slope"): other})
    assert augmentation.ratio_gap(m, "lstm", "lstm_robust", "soft", "slope", rmse=True) is None
    few = _walk_errors(rng, 2.0, walks=robustness.MIN_WALKS - 1)
    m = dataclasses.replace(m, walks={("lstm", "soft", "slope"): few, ("lstm_robust", "soft", "slope"): few})
    assert augmentation.ratio_gap(m, "lstm", "lstm_robust", "soft", "slope", rmse=True) is None


def test_pairs_trained_at_several_seeds_are_set_side_by_side_with_their_mean():
    """A twin is of the augmented network's seed. The pairs of each seed, listed by seed with their
    mean; on other ground the mean's interval is over draws of the walks every pair saw, and there is
    none where one pair saw other walks."""
    from walkbench.report.aggregate import CellRow, TargetErrors

    def row(cell, std, seed, params):
        return CellRow(cell=cell, status="ok", estimator="gru", seed=seed, params=params,
                       errors={"slope": TargetErrors(mean=0.0, std=std)})  # fmt: skip

    plain, aug = '{"dropout": 0.0}', '{"aug_dropout": 0.05, "dropout": 0.0}'
    rows = [
        row("gru_robust_seed1", 0.19, 1, aug),
        row("gru_dropout0", 0.10, 0, plain),
        row("gru_robust", 0.11, 0, aug),
        row("gru_dropout0_seed1", 0.20, 1, plain),
    ]
    entries = [str(r.entry) for r in rows]
    assert augmentation.pairs(rows, entries) == [
        ("gru_dropout0_seed1", "gru_robust_seed1", ""),
        ("gru_dropout0", "gru_robust", ""),
    ]
    assert augmentation.pairs(rows[:3], entries[:3]) == [("gru_dropout0", "gru_robust", "")]  # no twin at seed 1
    rng = np.random.default_rng(3)
    same = _walk_errors(rng, 2.0)
    worse = {0: dataclasses.replace(same, shifted=same.shifted * np.array([1.0, 2.0, 4.0]))}  # errors ×2 at seed 0
    worse[1] = dataclasses.replace(same, shifted=same.shifted * np.array([1.0, 3.0, 9.0]))  # ×3 at seed 1
    r, nan = robustness.Ratio, float("nan")
    ratios, walks = {}, {}
    for row_ in rows:
        entry, robust = str(row_.entry), "robust" in str(row_.entry)
        ratios[(entry, "dead", "slope")] = r(1.2 + 0.4 * row_.seed if robust else 4.0, nan, nan, nan)
        walks[(entry, "soft", "slope")] = worse[row_.seed] if robust else same
    for (entry, _, target), errors in walks.items():
        ratios[(entry, "soft", target)] = r(
            1.0, nan, nan, float(np.sqrt(errors.shifted[:, 2].sum() / errors.base[:, 2].sum()))
        )
    m = robustness.Matrix(
        entries=entries, shifts=[("dead", "dead r-foot force sensor", False), ("soft", "soft ground", True)],
        ratios=ratios, blind=set(), walks=walks,
    )  # fmt: skip
    gaps = [augmentation.ratio_gap(m, f"gru_dropout0{s}", f"gru_robust{s}", "soft", "slope", rmse=True)
            for s in ("", "_seed1")]  # fmt: skip
    draws = [augmentation._gap_draws(m, f"gru_dropout0{s}", f"gru_robust{s}", "soft", "slope", rmse=True)
             for s in ("", "_seed1")]  # fmt: skip
    lo, hi = np.quantile((draws[0][1] + draws[1][1]) / 2, [0.025, 0.975])
    d = [g.difference for g in gaps]
    assert np.allclose(d, [ratios[("gru_dropout0", "soft", "slope")].rmse_ratio * k for k in (1, 2)])
    assert all(not np.isclose(lo, g.lo) for g in gaps)  # the mean's interval, not either seed's
    listed = f"{d[0]:+.2f}, {d[1]:+.2f} (mean {np.mean(d):+.2f}"
    assert augmentation.seed_findings(m, rows) == [
        "gru_robust against gru_dropout0 at seeds 0, 1 (gru_robust, gru_robust_seed1, each beside its twin of "
        "that seed): slope σ in distribution over the twin's +10.0%, -5.0% (mean +2.5%), σ ratio to its own "
        "in-distribution σ, twin → augmented: dead ×4.00 → ×1.20, ×4.00 → ×1.60 (mean ×4.00 → ×1.40); on "
        f"other ground, the RMSE ratio minus the twin's: slope soft {listed}, 95 % interval over these walks "
        f"[{lo:+.2f}, {hi:+.2f}])."
    ]
    elsewhere = dataclasses.replace(same, base_walks=same.base_walks + 100)
    m.walks[("gru_dropout0_seed1", "soft", "slope")] = elsewhere
    m.walks[("gru_robust_seed1", "soft", "slope")] = dataclasses.replace(worse[1], base_walks=elsewhere.base_walks)
    assert augmentation.seed_findings(m, rows)[0].endswith(f"slope soft {listed}).")  # no interval: other walks
    del m.ratios[("gru_robust_seed1", "dead", "slope")]
    assert "dead" not in augmentation.seed_findings(m, rows)[0]  # a shift one seed lacks is left out
    assert augmentation.seed_findings(m, rows[1:3]) == []  # one seed: nothing to set side by side
    again = dataclasses.replace(rows[0], cell="gru_robust_again", seed=0)  # a second pair at seed 0
    twin = dataclasses.replace(rows[3], cell="gru_dropout0_again", seed=0)
    both = [*rows[1:3], again, twin]
    m.entries.extend(["gru_robust_again", "gru_dropout0_again"])
    assert augmentation.seed_findings(m, both) == []  # seeds 0 and 0: none


def test_the_coverage_map_draws_only_the_entries_with_a_predictive_sigma(tmp_path):
    from walkbench.report import fig_robustness

    shifts = [("dead", "dead r-foot force sensor", False)]
    bare = robustness.Matrix(entries=["svm"], shifts=shifts, ratios={}, blind=set())
    assert fig_robustness.coverage_figure(tmp_path / "none.png", bare) is None  # no σ: no map
    calibrated = robustness.Matrix(
        entries=["lstm", "svm"],
        shifts=shifts,
        ratios={},
        blind=set(),
        calibration={("lstm", "", "slope"): (0.95, 0.1), ("lstm", "dead", "slope"): (0.41, 3.0)},
    )
    path = fig_robustness.coverage_figure(tmp_path / "coverage.png", calibrated)
    assert path == tmp_path / "coverage.png" and path.stat().st_size > 1000
    assert calibrated.coverage("lstm", "dead", "slope") == 0.41 and calibrated.with_sigma() == ["lstm"]
    assert np.isnan(calibrated.coverage("lstm", "dead", "compliance"))
    # White at the promised 0.95, the deepest red at 0, a coverage of 1 only light blue.
    positions = fig_robustness._colour_position(np.array([0.0, 0.95, 1.0]))
    top = 0.5 + fig_robustness.OVER_NOMINAL  # the map is RdBu up to there
    assert np.allclose(positions * top, [0.0, 0.5, top])


def test_the_coverage_findings_set_a_widened_sigma_beside_its_plain_one_and_name_who_covers():
    shifts = [("noise", "forces noise 2 %", False), ("dead", "dead r-foot force sensor", False), ("soft", "soft", True)]
    c = {}
    for target in ("slope", "compliance"):
        c |= {
            ("lstm", "", target): (0.96, 0.1), ("lstm", "noise", target): (0.95, 0.1),
            ("lstm", "dead", target): (0.56, 9.0), ("lstm", "soft", target): (0.05, 20.0),
            ("lstm_novelty", "", target): (0.96, 0.1), ("lstm_novelty", "noise", target): (0.955, 0.1),
            ("lstm_novelty", "dead", target): (0.98, 1.0), ("lstm_novelty", "soft", target): (0.26, 5.0),
        }  # fmt: skip
    m = robustness.Matrix(
        entries=["lstm", "lstm_novelty", "mean"], shifts=shifts, ratios={}, blind={"mean"}, calibration=c
    )
    from walkbench.report.aggregate import CellRow

    rows = [CellRow(cell="lstm_novelty", status="ok", estimator="lstm", params='{"sigma_novelty": true}')]
    found = robustness.coverage_findings(m, rows)
    # The unchanged noise shift and the terrain shift are left out of the pair's sentence.
    assert found[0] == (
        "Coverage of the 95 % interval, lstm → lstm_novelty (σ widened by novelty): slope in distribution "
        "0.96 → 0.96, dead 0.56 → 0.98; "
        "compliance in distribution 0.96 → 0.96, dead 0.56 → 0.98."
    )
    assert found[1] == "Covering at least 0.85 under every sensor shift, on both targets: lstm_novelty (lowest 0.95)."
    c[("lstm_novelty", "dead", "slope")] = (0.80, 1.0)
    assert robustness._what_changed('{"aug_noise": 0.02, "sigma_novelty": true}') == (
        " (augmented training, σ widened by novelty)"
    )
    assert robustness._what_changed('{"aug_groups": "forces"}') == ""  # which sensors, at no rate: none
    assert robustness._what_changed('{"aug_noise": 0.02, "dropout": 0.0}') == " (augmented training, dropout 0.0)"
    assert robustness.coverage_findings(m)[1] == (
        "No estimator's interval covers 0.85 under every sensor shift; the closest is lstm_novelty (its lowest 0.80)."
    )
