"""``bench check-estimator`` and the pytest helper: the conformance suite on a tiny real dataset."""

from __future__ import annotations

import functools

from walkbench.estimators.conformance import CHECKS, NoAcceptedSpec, check_estimator, declined
from walkbench.simulation.dataset import generate, make_config
from walkbench.simulation.errors import ConfigError

from .harness.data import load_splits
from .harness.estimator_params import resolve_estimator


@functools.cache
def tiny_dataset() -> str:
    """Three 4-second walks in the cache: enough windows to exercise an estimator, made once."""
    return str(generate(make_config("quick", episodes=3, seconds=4.0, seed=5), jobs=1))


def make_data(window: int, width: int = 8, features: str = "all", targets: str = "both"):
    splits = _splits(tiny_dataset(), window, features, targets)
    return splits.train, splits.val


@functools.lru_cache(maxsize=32)
def _splits(folder: str, window: int, features: str, targets: str):
    return load_splits(folder, window=window, features=features, targets=targets)


def check(name: str) -> tuple[list[str], list[str]]:
    """Run every conformance check on the estimator registered as ``name``: the checks passed, and
    the specs its ``skip`` declined (``"window=1 (reason)"``). ``ConfigError`` when it accepts none."""
    cls = resolve_estimator(name)
    try:
        skipped = declined(cls)
    except NoAcceptedSpec as exc:
        raise ConfigError(f"{name}: {exc}") from None
    return check_estimator(cls, make_data), skipped


def assert_conforms(name_or_class) -> list[str]:
    """The pytest helper: ``assert_conforms("my-estimator")`` or ``assert_conforms(MyEstimator)``."""
    cls = resolve_estimator(name_or_class) if isinstance(name_or_class, str) else name_or_class
    return check_estimator(cls, make_data)


__all__ = ["CHECKS", "assert_conforms", "check", "make_data", "tiny_dataset"]
