"""The thesis comparison made fair: the stretch statistic, the oracle rules, both units, and the suite
steps that write them."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from walkbench.harness import references, stretches
from walkbench.harness.loop_spec import parse_datasets
from walkbench.harness.shift import table_value
from walkbench.report import thesis_gap
from walkbench.report.aggregate import CellDocument, CellRow, TargetErrors
from walkbench.report.ranking import comparable
from walkbench.simulation.dataset import make_config
from walkbench.simulation.errors import ConfigError


def test_the_stretch_sigma_is_each_run_s_own_standard_deviation_on_a_constructed_case():
    error = np.array([1.0, -1.0] * 50 + [0.0] * 100)  # σ 1 over the first 100, 0 over the last 100
    starts, sigmas = stretches.stretch_sigmas(error, length=100, stride=50)
    assert starts.tolist() == [0, 50, 100]
    assert sigmas == pytest.approx([1.0, math.sqrt(0.5), 0.0], abs=1e-12)
    rng = np.random.default_rng(3)
    noisy = rng.normal(0.3, 2.0, 1234)
    starts, sigmas = stretches.stretch_sigmas(noisy, length=200, stride=37)
    assert sigmas == pytest.approx([noisy[s : s + 200].std() for s in starts], rel=1e-9)
    assert len(stretches.stretch_sigmas(noisy, length=2000, stride=100)[1]) == 0  # shorter than a stretch
    s = stretches.summary(np.array([0.05, 0.1, 0.2, 0.3]), reference=0.1)
    assert s["share_below"] == 0.5 and s["min"] == 0.05 and s["median"] == pytest.approx(0.15)
    walk = np.array([0] * 5 + [1] * 5 + [2] * 5)
    assert stretches.joins_in(walk, np.array([0, 3, 5, 8]), 7).tolist() == [1, 1, 1, 1]
    assert stretches.joins_in(walk, np.array([0]), 15).tolist() == [2]


@pytest.mark.parametrize(
    "table, needle",
    [
        ({"length": 0}, "stretches.length = 0"),
        ({"stride": 1.5}, "stretches.stride = 1.5"),
        ({"length": True}, "stretches.length = True"),
        ({"span": 3}, "unknown key 'span'"),
        (3, "must be a table"),
    ],
)
def test_a_bad_stretches_table_is_one_line_naming_the_file(tmp_path, table, needle):
    with pytest.raises(ConfigError, match="suite.toml") as caught:
        stretches.parse_stretches(tmp_path / "suite.toml", table)
    assert needle in str(caught.value) and "\n" not in str(caught.value)


def _frame() -> pd.DataFrame:
    """One walk over four segments (chunk positions 1, 2, 0, 1: flat, -m1, a new m1, flat) of
    slopes 0, -3, 4, 0 deg; the hip's segment is unseen on the first sample after each crossing."""
    segment = np.array([1, 1, 2, 2, 2, 3, 3, 4])
    slope = np.array([0.0, 0.0, -3.0, -3.0, -3.0, 4.0, 4.0, 0.0])
    kp = np.array([1500.0, 1500.0, 2500.0, 2500.0, 2500.0, 1000.0, 1000.0, 2000.0])
    seen = np.array([True, True, False, True, True, False, True, False])
    return pd.DataFrame(
        {
            "episode": 0,
            "segment": segment,
            "label_seen": seen,
            "slope": slope,
            "compliance": kp,
            "slope_stance": [0.0, 0.0, 0.0, -3.0, -3.0, -3.0, 4.0, 4.0],
            "compliance_stance": [1500.0, 1500.0, 1500.0, 2500.0, 2500.0, 2500.0, 1000.0, 1000.0],
        }
    )


def test_the_oracle_rules_on_a_hand_made_walk():
    predicted = references.rule_predictions(_frame(), {"slope": 0.5, "compliance": 2000.0})
    # Last touched: the hip's label once seen, before that the segment behind's.
    assert predicted["last_touched"]["slope"].tolist() == [0.0, 0.0, 0.0, -3.0, -3.0, -3.0, 4.0, 4.0]
    assert predicted["last_touched"]["compliance"][[2, 5, 7]].tolist() == [1500.0, 2500.0, 1000.0]
    # The pattern: unseen -m1 (position 2) is minus the slope two segments back (none here: the
    # training mean's negative), a new m1 (position 0) the training mean, a flat one (position 1) 0.
    assert predicted["pattern"]["slope"].tolist() == [0.0, 0.0, -0.5, -3.0, -3.0, 0.5, 4.0, 0.0]
    assert predicted["pattern"]["compliance"][[2, 5, 7]].tolist() == [2000.0] * 3
    assert predicted["stance"]["slope"].tolist() == _frame()["slope_stance"].tolist()
    # σ by hand of the last-touched rule's slope errors: 3, 7, -4 at the unseen samples, 0 elsewhere.
    error = predicted["last_touched"]["slope"] - _frame()["slope"].to_numpy()
    assert error.tolist() == [0, 0, 3, 0, 0, -7, 0, 4]
    assert error.std() == pytest.approx(math.sqrt(74 / 8 - (0 / 8) ** 2))
    # A dataset made before walks recorded what was seen has no rule to score.
    assert references.rule_predictions(_frame().drop(columns="label_seen"), {"slope": 0, "compliance": 0}) == {}


def test_segment_length_is_a_checked_dataset_and_terrain_key(tmp_path):
    assert make_config("quick", segment_length=8.0).sim.terrain.segment_length == 8.0
    assert make_config("quick").sim.terrain.segment_length == 4.0  # the default ground, unchanged
    for bad in (0.1, 1000.0, True, "8"):
        with pytest.raises(ConfigError, match="segment length must be in"):
            make_config("quick", segment_length=bad)
    datasets = parse_datasets(tmp_path / "s.toml", {"long": {"segment_length": 8}})
    assert datasets["long"].config("quick").sim.terrain.segment_length == 8.0
    with pytest.raises(ConfigError, match=r"segment_length = 0.2: expected metres in \[0.5, 100\]"):
        table_value("s.toml: datasets.long", "segment_length", 0.2)


def _row(cell: str, std: tuple[float, float], phys: tuple[float, float], **kw) -> CellRow:
    errors = {
        t: TargetErrors(mean=0.0, std=s, std_phys=p, std_far=s / 2, std_near=s * 2)
        for t, s, p in zip(("slope", "compliance"), std, phys)
    }
    return CellRow(cell=cell, status="ok", estimator="lstm", window=30, width=128, features="all", targets="both",
                   label_source="hip", errors=errors, **kw)  # fmt: skip


def test_both_units_set_ours_against_the_thesis_s_own_training_sigma():
    rows = [_row("shared", (0.172, 0.156), (0.413, 89.3))]
    header, body = thesis_gap.units_table(rows)
    assert header[1:7] == ["slope σ ours", "thesis", "ratio", "ours (deg)", "thesis (deg)", "ratio"]
    # 0.084 normalised is 0.242 deg at the thesis's 2.88 deg; 0.413 / 0.242 = 1.71, not 2.05.
    assert body[0][1:7] == ["0.1720", "0.0840", "2.05", "0.413", "0.242", "1.71"]
    assert body[0][10:13] == ["89.3", "64.6", "1.38"]
    docs = {"shared": CellDocument(metrics={"test": {t: {"share_near": 0.25} for t in ("slope", "compliance")}},
                                   predictions=pd.DataFrame())}  # fmt: skip
    found = thesis_gap.decomposition(rows, docs, thesis_gap.Conditions(None, None, None))
    assert "(×2.05) is 0.413 against 0.242 deg in physical units (×1.71)" in found[0]
    assert "our training labels' σ is 2.4 deg, the thesis's 2.88 deg" in found[0]


def test_the_long_segment_prediction_halves_the_share_near_a_boundary():
    short = _row("shared", (0.2, 0.2), (0.5, 100.0))  # σ far 0.1, σ near 0.4
    predicted = thesis_gap.predicted_long_sigma(short, share_near=0.25, target="slope")
    assert predicted == pytest.approx(math.sqrt(0.125 * 0.4**2 + 0.875 * 0.1**2))


def test_a_cell_on_other_walks_is_not_compared_with_the_suite_s_own():
    rows = [_row("shared", (0.2, 0.2), (0.5, 100.0)), _row("long_segments", (0.1, 0.1), (0.2, 50.0), dataset="long")]
    assert comparable(rows)["lstm"][30].cell == "shared"


def test_a_suite_with_stretches_writes_them_and_the_oracle_references(tmp_path, tiny_dataset):
    from walkbench.harness.suite_runner import run_suite
    from walkbench.report.report import write_report

    suite = tmp_path / "gap.toml"
    suite.write_text('name = "gap"\nwindow = 5\ntrials = 1\n[cells.shared]\nestimator = "mean"\n'
                     "[stretches]\nlength = 20\nstride = 10\n")  # fmt: skip
    lines: list[str] = []
    folder = run_suite(str(suite), profile="quick", data=str(tiny_dataset), out=tmp_path / "s", log=lines.append)
    table = pd.read_parquet(folder / stretches.STRETCHES_TABLE)
    assert set(table["target"]) == {"slope", "compliance"} and (table["length"] == 20).all()
    assert (table["sigma"] >= 0).all() and np.diff(table[table.target == "slope"]["start"]).min() == 10
    refs = json.loads((folder / references.REFERENCES).read_text())
    assert set(refs["rules"]) == set(references.RULES) and refs["label_spread"]["val"]["slope"]["mean_label_loss"] > 0
    # The mean estimator's errors over the joined test walks, by hand: its stretches are theirs.
    kept = json.loads(next((folder / "cells").glob(f"*/{stretches.STRETCHES_DOC}")).read_text())
    assert kept["plan"] == {"length": 20, "stride": 10} and kept["n_estimates"] > 20
    text = write_report(folder)[0].read_text()
    assert "The floor that label timing sets: oracle references" in text
    # A kept document another plan made is made again, not reused.
    suite.write_text(suite.read_text().replace("stride = 10", "stride = 5"))
    run_suite(str(suite), profile="quick", data=str(tiny_dataset), out=tmp_path / "s", log=lines.append)
    again = pd.read_parquet(folder / stretches.STRETCHES_TABLE)
    assert np.diff(again[again.target == "slope"]["start"]).min() == 5


def test_an_oracle_rule_on_the_tiny_dataset_against_a_sigma_computed_by_hand(tiny_dataset, tmp_path):
    import shutil

    from walkbench.harness.data import load_dataset
    from walkbench.harness.runner import TEST_WINDOWS
    from walkbench.simulation.dataset import load_split

    # The tiny test walk crosses one boundary, seen at once; here its first 20 samples past the
    # crossing are unseen, as when both feet are still behind.
    data = tmp_path / "data"
    shutil.copytree(tiny_dataset, data)
    test = load_split(data, "test")
    crossing = int(np.flatnonzero(np.diff(test["segment"].to_numpy()))[0]) + 1
    test.loc[crossing : crossing + 19, "label_seen"] = False
    test.to_parquet(data / "test.parquet", index=False)
    train = load_split(data, "train")
    # The last-touched rule sample by sample: the hip's label once seen, else the last label the hip
    # had over another segment of the walk.
    predicted = []
    for _, part in test.groupby("episode", sort=False):
        last_segment, last_label, behind = None, None, float(train["slope"].mean())
        for segment, label, seen in zip(part["segment"], part["slope"], part["label_seen"]):
            if segment != last_segment and last_segment is not None:
                behind = last_label
            last_segment, last_label = segment, label
            predicted.append(label if seen else behind)
    ends = load_dataset(data, window=references.WINDOW).splits.test.evenly_spaced(TEST_WINDOWS).ends
    error = (np.array(predicted)[ends] - test["slope"].to_numpy()[ends]) / train["slope"].std(ddof=0)
    by_hand = float(np.std(error))
    assert by_hand > 0
    assert references.rule_metrics(data)["last_touched"]["slope"]["std"] == pytest.approx(by_hand, rel=1e-9)


def test_the_decomposition_reads_every_step_from_the_suite_s_files():
    rows = [_row("shared", (0.172, 0.156), (0.413, 89.3))]  # σ far 0.086, near 0.344
    docs = {"shared": CellDocument(metrics={"test": {t: {"share_near": 0.25} for t in ("slope", "compliance")}},
                                   predictions=pd.DataFrame())}  # fmt: skip
    frame = pd.DataFrame(
        [
            {"cell": "shared", "cell_key": "k", "target": t, "start": 100 * k, "length": 2000, "sigma": v, "joins": 1}
            for t in ("slope", "compliance")
            for k, v in enumerate([0.08, 0.15, 0.17, 0.2])
        ]  # fmt: skip
    )
    rule = {"std": 0.01, "std_far": 0.0, "std_near": 0.02}
    refs = {
        "rules": {"pattern": {"slope": rule, "compliance": {**rule, "std_far": None}}},
        "label_spread": {"val": {t: {"mean_label_loss": 1.0, "rms_phys": 2.4, "sigma_phys": 2.4}
                                 for t in ("slope", "compliance")}},
    }  # fmt: skip
    found = thesis_gap.decomposition(rows, docs, thesis_gap.Conditions(frame, refs, {"shared": {"slope": 0.12}}))
    slope = [f for f in found if f.startswith("slope")]
    assert "over 4 stretches σ has median 0.160" in slope[1]
    assert "25.0% of them are at or below the thesis's 0.084" in slope[1]
    assert "the network's σ, still normalised by its training σ, is 0.120 against 0.172" in slope[2]
    # The floor's share of our error variance: 0.25 * 0.02² / 0.172².
    assert f"accounts for {0.25 * 0.02**2 / 0.172**2:.1%} of our error variance" in slope[3]
    physical = 0.413 / (0.084 * 2.88)  # ours and the thesis's σ in degrees
    assert slope[4] == (
        f"slope, what is left: ×{physical:.2f} in physical units, ×{physical * 0.12 / 0.172:.2f} on the gentler "
        "ground; far from a boundary our σ (0.086) is not below the thesis's 0.084 either."
    )
    assert thesis_gap.stretch_plan(thesis_gap.Conditions(frame, None, None)) == (2000, 100)
    oracle = thesis_gap.oracle_table(rows, thesis_gap.Conditions(None, refs, None))
    assert oracle[1][0][4:7] == ["0.0100", "–", "0.0200"]  # a null in references.json prints as a dash
