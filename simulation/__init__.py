"""The walker and its world: a planar SIMBICON biped on sloped, compliant ground, and the dataset it makes.

- The walk: ``config`` (every setting, as frozen dataclasses), ``biped`` and ``kinematics`` (the
  body in pybullet), ``controller`` (SIMBICON), ``contact`` (the compiled spring-damper sole),
  ``terrain`` (segments and the per-walk recipe), ``sensors`` (the 30 Hz features), ``walking``
  (one walk's loop), ``belief`` (the terrain-aware controller's belief sources and its law).
- The dataset: ``dataset`` (generate, verify, load), ``walks`` (finished walks kept for a resume),
  ``parallel`` (the one fan-out over processes), ``integrity`` (checksums and schema hash),
  ``show`` (figures of a dataset), ``aggregate`` (one dataset's walks added to another's
  training split: a DAgger round's data).
- The files: ``cache``, ``outputs`` (where walkbench may write), ``atomic`` (folders published
  whole), ``replace`` (a file written whole, never through a link), ``jsonio``, ``lock``,
  ``progress``, ``version``, ``errors``; ``arguments``, the public functions' arguments checked.
- For figures of a walk: ``frames`` (one pose a sample) and ``figure_text`` (names drawn as written).
- ``vocabulary``: the words the three packages share (targets and units, groups, profiles, ...).

Import-light on purpose: pybullet and numba load only when a walk is simulated.
"""

from .config import PROFILES, DatasetConfig, SimConfig
from .errors import ConfigError, DatasetError, WalkbenchError

__all__ = ["PROFILES", "DatasetConfig", "SimConfig", "ConfigError", "DatasetError", "WalkbenchError"]
