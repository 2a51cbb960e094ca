"""The Python API: what the ``bench`` commands do, as functions, composed as the CLI composes them.

The harness runs and the report package draws; a run made here gets its three figures like one made
by ``bench run``, and a suite's cells likewise, so a folder made from Python and one made from the
command line are the same.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .harness.spec import RunSpec


def run(spec: RunSpec, **options: Any) -> Path:
    """``bench run``: train and test ``spec``, write its run folder (with figures) and return it."""
    from .harness.runner import run as run_spec
    from .report.figures import run_figures

    return run_spec(spec, figures=run_figures, **options)


def run_suite(name_or_file: str, **options: Any) -> Path:
    """``bench suite`` without the report: run every cell (with figures); return the suite folder."""
    from .harness.suite_runner import run_suite as run_cells
    from .report.figures import run_figures

    return run_cells(name_or_file, figures=run_figures, **options)
