"""walkbench: terrain estimators for a simulated biped, compared on one shared dataset.

One installed package; the repository keeps a folder per concern, linked in here:

- ``walkbench.simulation`` (``simulation/``): the walker, its ground and the dataset files it makes.
- ``walkbench.estimators`` (``estimators/``): the estimator contract (``base``), the built-ins, the
  registry of plugins, the online streamers and the conformance suite.
- ``walkbench.harness`` (``benchmarks/harness/``): runs estimators on the dataset and writes what
  they measured (run specs, window sets, metrics, runs, suites, the CI regression). It never draws.
- ``walkbench.report`` (``benchmarks/report/``): reads finished suite folders and writes tables,
  rankings, figures and the report files. It never trains.
- ``walkbench.api``, ``walkbench.cli``, ``walkbench.check``: the Python API below, the ``bench``
  command, and the conformance entry point for a plugin's tests; each composes the harness and the
  report as the others do.

Data flows one way: simulation, then dataset files, estimators, metrics, reports; a package never
imports one after it in that list (a contract CI checks). The names below are the Python API,
imported on first use so that ``import walkbench`` stays light, and the errors every public
function raises: ``ConfigError`` (bad input, said in one line) and ``DatasetError`` are both a
``WalkbenchError``. The old top-level names ``estimators``, ``simulation`` and ``benchmarks`` still
import, with a ``DeprecationWarning`` (``walkbench._aliases``). The performance scripts in
``benchmarks/perf/`` are run from a checkout and are not installed.
"""

from __future__ import annotations

import importlib

from .simulation.errors import ConfigError, DatasetError, WalkbenchError

_API = {
    "RunSpec": "walkbench.harness.spec",
    "load_splits": "walkbench.harness.data",
    "run": "walkbench.api",
    "evaluate": "walkbench.harness.runner",
    "load_streamer": "walkbench.harness.online_model",
    "run_suite": "walkbench.api",
    "write_report": "walkbench.report.report",
    "generate": "walkbench.simulation.dataset",
    "make_config": "walkbench.simulation.dataset",
}
__all__ = [  # the API names resolve through __getattr__
    "ConfigError",
    "DatasetError",
    "RunSpec",
    "WalkbenchError",
    "evaluate",
    "generate",
    "load_splits",
    "load_streamer",
    "make_config",
    "run",
    "run_suite",
    "write_report",
]


def __getattr__(name: str):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'walkbench' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_API})
