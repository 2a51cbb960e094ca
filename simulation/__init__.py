"""The walker and its world: a planar SIMBICON biped on sloped, compliant ground, and the dataset it makes.

Import-light on purpose: pybullet and numba load only when a walk is simulated.
"""

from .config import PROFILES, DatasetConfig, SimConfig
from .errors import ConfigError, DatasetError, WalkbenchError

__all__ = ["PROFILES", "DatasetConfig", "SimConfig", "ConfigError", "DatasetError", "WalkbenchError"]
