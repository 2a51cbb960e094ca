"""The README's result blocks say what the committed reports computed, and what they show exists.

Each block between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->`` is taken from one committed
report: every table row and every finding in it must be a line of that report as the code wrote it,
so that a rerun whose numbers moved cannot leave the README quoting the old ones.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()
#: Each README block and the report it is taken from.
BLOCKS = {
    "headline": "results/thesis/report.md",
    "compare": "results/compare/report.md",
    "robustness": "results/robustness/report.md",
    "closed-loop": "results/closed-loop/report.md",
}


def _block(name: str) -> str:
    start, end = f"<!-- {name}:start -->\n", f"<!-- {name}:end -->"
    assert README.count(start) == 1 and README.count(end) == 1, f"README must hold one {name} block"
    return README.split(start, 1)[1].split(end, 1)[0]


@pytest.mark.parametrize("name", sorted(BLOCKS))
def test_every_row_and_finding_of_a_readme_block_is_a_line_of_its_report(name):
    report = set((ROOT / BLOCKS[name]).read_text().splitlines())
    quoted = [line for line in _block(name).splitlines() if line.startswith(("|", "- "))]
    assert quoted, f"the {name} block quotes no row or finding"
    stale = [line for line in quoted if line not in report]
    assert not stale, f"README's {name} block quotes lines its report does not hold: {stale[:3]}"


def test_every_result_file_the_readme_links_exists():
    linked = set(re.findall(r"\]\((results/[^)#]+)", README))
    assert linked and not [path for path in sorted(linked) if not (ROOT / path).is_file()]
