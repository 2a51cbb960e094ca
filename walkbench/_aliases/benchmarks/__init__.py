"""Deprecated: ``benchmarks`` is an alias; see ``walkbench._aliases``."""

import sys

from walkbench._aliases import stand_in

stand_in(sys.modules[__name__])
