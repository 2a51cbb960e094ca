"""The public Python functions answer a wrong argument with one ``ConfigError`` line naming it,
before any work: never a ``TypeError`` from inside pathlib, never a silent rounding."""

import pytest

import walkbench
from walkbench.harness.spec import RunSpec
from walkbench.simulation.dataset import generate, make_config
from walkbench.simulation.errors import ConfigError


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: walkbench.run(RunSpec(estimator="mean", out=3)), "out must be a path"),
        (lambda: walkbench.run(RunSpec(estimator="mean", data=["a"])), "data must be a path"),
        (lambda: walkbench.run("mean"), "run takes a RunSpec, got str"),
        (lambda: walkbench.load_splits(3, window=5), "folder must be a path"),
        (lambda: walkbench.load_splits(None, window=5), "folder must be a path"),
        (lambda: walkbench.load_splits("x", window=True), "window must be a whole number"),
        (lambda: walkbench.load_streamer(3), "run_folder must be a path"),
        (lambda: walkbench.load_streamer(b"", "exact"), "run_folder must be a path"),
        (lambda: generate(3), "generate takes a DatasetConfig"),
        (lambda: generate(make_config("quick"), out=4.5), "out must be a path"),
        (lambda: make_config("quick", seed=1.5), "seed must be a whole number"),
        (lambda: make_config("quick", seed="7"), "seed must be a whole number"),
        (lambda: make_config("quick", seed=True), "seed must be a whole number"),
        (lambda: make_config("quick", seed=-1), "seed must be a whole number"),
        (lambda: make_config(3), "unknown profile 3"),
    ],
)
def test_a_wrong_argument_is_one_config_error_line(call, needle):
    with pytest.raises(ConfigError, match=needle) as caught:
        call()
    assert "\n" not in str(caught.value)


def test_a_window_longer_than_every_walk_is_refused_before_the_splits_are_read(tiny_dataset, monkeypatch):
    from walkbench.harness import data

    monkeypatch.setattr(data, "load_split", lambda *a: pytest.fail("a split was read"))
    with pytest.raises(ConfigError, match="longer than the longest walk"):
        walkbench.load_splits(tiny_dataset, window=10**9)
