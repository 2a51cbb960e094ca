"""Every registered estimator passes the conformance suite (found automatically, as plugins are)."""
import pytest

from benchmarks.check import assert_conforms
from estimators import registry


@pytest.mark.parametrize("name", sorted(registry.available()))
def test_registered_estimator_conforms(name):
    passed = assert_conforms(name)
    assert len(passed) >= 7


def test_a_broken_estimator_fails_the_suite():
    """The suite can fail: an estimator whose predictions ignore the seed contract is caught."""
    import numpy as np

    from estimators.mean import Mean

    class Jittery(Mean):
        name = "jittery"

        def predict(self, X, return_std=False):
            return super().predict(X) + np.random.default_rng().normal(size=1)

    with pytest.raises(AssertionError, match="Jittery: check_"):
        assert_conforms(Jittery)
