"""``benchmarks.spec.RunSpec``, the name scripts written for earlier versions import; the spec lives in
``benchmarks.harness.spec`` and the Python API is ``benchmarks`` (``from benchmarks import RunSpec``)."""

from .harness.spec import RunSpec, parse_param

__all__ = ["RunSpec", "parse_param"]
