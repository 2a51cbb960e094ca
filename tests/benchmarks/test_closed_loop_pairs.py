"""A DAgger round judged walk by walk: the falls it prevented and added against the same estimator's
other training, on the same walks, and the exact sign test of the two."""

import math

import pandas as pd
import pytest

from walkbench.harness.closed_loop import COLUMNS
from walkbench.harness.loop_runner import LOOP_TABLE
from walkbench.report.closed_loop import findings, p_value, paired_falls, ranking, read, sign_test


def _walks(walker: tuple[str, str, str], fell: list[bool], terrain: str = "g") -> list[dict]:
    controller, estimator, training = walker
    rows = []
    for k, f in enumerate(fell):
        row = dict.fromkeys(COLUMNS, math.nan)
        row.update(terrain=terrain, slope_max=20.0, stiffness_lo=1000.0, stiffness_hi=3000.0, seed=5, walk=k)
        row.update(controller=controller, estimator=estimator, training=training, cell="", fell=f, stalled=False)
        row.update(clips=0, fall_time=1.0 if f else math.nan, distance_m=10.0, speed_mps=1.0)
        rows.append(row)
    return rows


@pytest.fixture
def loop(tmp_path):
    adapted, dagger = ("estimated", "lstm", "adapted_gait"), ("estimated", "lstm", "dagger")
    rows = _walks(("blind", "", ""), [True] * 6) + _walks(("oracle", "", ""), [False] * 6)
    rows += _walks(adapted, [True, True, True, False, False, False])  # walks 0-2 fell
    rows += _walks(dagger, [False, False, True, True, False, False])  # 0, 1 no longer; 3 newly
    pd.DataFrame(rows, columns=COLUMNS).to_parquet(tmp_path / LOOP_TABLE, index=False)
    return read(tmp_path), adapted, dagger


def test_the_falls_a_round_prevented_and_added_are_counted_walk_by_walk(loop):
    walks, adapted, dagger = loop
    assert paired_falls(walks, adapted, dagger) == (2, 1)
    assert paired_falls(walks, dagger, adapted) == (1, 2)
    assert paired_falls(walks, adapted, adapted) == (0, 0)


def test_the_sign_test_is_the_exact_binomial_one():
    assert sign_test(2, 0) == 0.5  # 2 * (1/2)^2
    assert sign_test(4, 1) == pytest.approx(2 * 6 / 32)  # 2 * (C(5,0) + C(5,1)) / 2^5
    assert sign_test(1, 4) == sign_test(4, 1)
    assert sign_test(3, 3) == 1.0 and sign_test(0, 0) == 1.0
    assert sign_test(10, 0) == pytest.approx(2 / 1024)


def test_the_report_says_what_the_round_prevented_and_added(loop):
    walks, _, _ = loop
    text = findings(walks, ranking(walks, [], {}))
    assert (
        "One DAgger round: lstm fell 2 times on every ground together after it, against 3 (adapted_gait); "
        "walk by walk against adapted_gait, it prevented 2 falls and added 1 (two-sided sign test p = 1.00)."
    ) in text


def test_a_small_p_keeps_a_significant_digit():
    assert p_value(sign_test(16, 3)) == "= 0.004"  # 2 * (1 + 19 + 171 + 969) / 2^19 = 0.0044
    assert p_value(sign_test(4, 1)) == "= 0.38"
    assert p_value(1.0) == "= 1.00"
    assert p_value(sign_test(20, 0)) == "< 0.001"
