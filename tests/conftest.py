"""Shared test set-up: a private cache folder, so tests never touch the user's cache."""
import os
import tempfile

import pytest


def pytest_configure(config):
    os.environ["WALKBENCH_CACHE"] = tempfile.mkdtemp(prefix="walkbench-test-cache-")


@pytest.fixture(scope="session")
def tiny_dataset():
    """A small dataset in the test cache, made once: 3 walks of 4 s."""
    from simulation.dataset import generate, make_config

    return generate(make_config("quick", episodes=3, seconds=4.0, seed=11))
