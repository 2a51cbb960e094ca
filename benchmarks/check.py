"""The conformance suite's pytest helper under the name plugin tests import (``from benchmarks.check
import assert_conforms``); it lives in ``benchmarks.harness.check``."""

from __future__ import annotations

from .harness.check import CHECKS, assert_conforms, check, make_data, tiny_dataset

__all__ = ["CHECKS", "assert_conforms", "check", "make_data", "tiny_dataset"]
