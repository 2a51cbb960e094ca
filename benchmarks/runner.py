"""``benchmarks.runner.run``, the name scripts written for earlier versions import; the runner itself
is ``benchmarks.harness.runner`` and the Python API is ``benchmarks`` (``from benchmarks import run``)."""

from .api import run
from .harness.runner import evaluate

__all__ = ["evaluate", "run"]
