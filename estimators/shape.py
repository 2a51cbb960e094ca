"""``InputShape``: what an estimator was fitted on (window length, features, targets), in a module of
its own so that the contract (``base``) and the streamers (``stream``) both import it."""

from __future__ import annotations

from typing import NamedTuple


class InputShape(NamedTuple):
    """What an estimator was fitted on: the window length and how many features and targets."""

    window: int
    n_features: int
    n_targets: int
