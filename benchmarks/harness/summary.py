"""Plain-text lines for the terminal: a run's selected trial, and one number of a table.

What ``bench run`` and ``bench eval`` print once the run or the test is written; the numbers come
from the records, nothing is computed here.
"""

from __future__ import annotations

import math

from walkbench.simulation.vocabulary import TARGETS

from .records import RunResult
from .timing import Conditions


def number(value: float | None, width: int, digits: int) -> str:
    """A metric for a table; ``-`` for one that has no value (null in the JSON, NaN in memory)."""
    if value is None or not math.isfinite(value):
        return f"{'-':>{width}}"
    return f"{value:{width}.{digits}f}"


def summary_table(result: RunResult) -> str:
    """A short plain-text table of a run's selected trial."""
    rows = [f"{'target':<11} {'mean':>8} {'std':>7} {'std_far':>8} {'std_near':>9} {'std (phys)':>12}"]
    for target, m in result.test.items():
        unit = TARGETS.get(target, "")
        rows.append(
            f"{target:<11} {number(m['mean'], 8, 4)} {number(m['std'], 7, 4)} {number(m['std_far'], 8, 4)} "
            f"{number(m['std_near'], 9, 4)} {number(m['std_phys'], 8, 3)} {unit}"
        )
    rows.append(
        f"selected trial {result.selected_trial + 1} of {len(result.trials)}: "
        f"val loss {result.selected.best_val_loss:.4f}; n_params {result.n_params}; "
        f"{result.n_test} test windows; predict {result.predict_us_per_window:.0f} us/window"
        + (f" ({timed.text()})" if (timed := Conditions.from_document(result.timing)) else "")
    )
    return "\n".join(rows)
