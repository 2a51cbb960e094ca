"""``benchmarks.data.load_splits``, the name scripts written for earlier versions import; the window
sets come from ``benchmarks.harness.data`` and the Python API is ``benchmarks`` (``from benchmarks
import load_splits``)."""

from .harness.data import load_splits, select_features, stats_of

__all__ = ["load_splits", "select_features", "stats_of"]
