"""walkbench's benchmark side: the ``bench`` command line on top of two packages.

- ``benchmarks.harness``: runs estimators on the shared dataset and writes what they measured
  (run specs, window sets, metrics, runs, suites, the CI regression). It never draws.
- ``benchmarks.report``: reads finished suite folders and writes tables, rankings, figures and the
  report files. It never trains.
- ``benchmarks.cli``: the ``bench`` command, a thin layer that composes the two.

The performance scripts in ``benchmarks/perf/`` are run from a checkout and are not installed.
The names below are the Python API (what the CLI calls), imported on first use so that
``import benchmarks`` stays light.
"""

from __future__ import annotations

import importlib

_API = {
    "RunSpec": "benchmarks.harness.spec",
    "load_splits": "benchmarks.harness.data",
    "run": "benchmarks.api",
    "evaluate": "benchmarks.harness.runner",
    "load_streamer": "benchmarks.harness.online_model",
    "run_suite": "benchmarks.api",
    "write_report": "benchmarks.report.report",
}
__all__ = sorted(_API)


def __getattr__(name: str):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'benchmarks' has no attribute {name!r}")
