"""Every registered estimator passes the conformance suite (found automatically, as plugins are)."""

import numpy as np
import pytest

from walkbench.check import assert_conforms
from walkbench.estimators import registry
from walkbench.estimators.conformance import CHECKS

#: Every check of the suite, in its order: an estimator passes all of them or fails the suite.
ALL_CHECKS = [check.__name__ for check in CHECKS]


def test_the_suite_holds_the_ten_checks():
    assert ALL_CHECKS == [
        "check_init_stores_params",
        "check_get_params_round_trip",
        "check_predict_before_fit_raises",
        "check_fit_returns_self_and_output",
        "check_same_seed_same_predictions",
        "check_save_load_round_trip",
        "check_windows_features_and_targets",
        "check_stream_exact_equals_predict",
        "check_stream_modes",
        "check_stream_after_save_load",
    ]


@pytest.mark.parametrize("name", sorted(registry.available()))
def test_registered_estimator_conforms(name):
    assert assert_conforms(name) == ALL_CHECKS


def test_the_thesis_lstm_conforms_at_full_width():
    """The one conformance run at the thesis's width, 128 units a layer (the other runs are 8 wide)."""
    from walkbench.estimators.lstm import LSTM

    class FullWidthLSTM(LSTM):
        @classmethod
        def test_params(cls):
            return {**LSTM.test_params(), "width": 128}

    assert FullWidthLSTM.test_params()["width"] == LSTM().get_params()["width"] == 128
    assert assert_conforms(FullWidthLSTM) == ALL_CHECKS


def test_a_broken_estimator_fails_the_suite():
    """The suite can fail: an estimator whose predictions ignore the seed contract is caught."""
    import numpy as np

    from walkbench.estimators.mean import Mean

    class Jittery(Mean):
        name = "jittery"

        def predict(self, X, return_std=False):
            return super().predict(X) + np.random.default_rng().normal(size=1)

    with pytest.raises(AssertionError, match="Jittery: check_"):
        assert_conforms(Jittery)


LONG_HISTORY = '''
from walkbench.estimators.mean import Mean


class LongHistory(Mean):
    """Like a TCN whose receptive field needs 16 steps: it declines shorter windows."""

    name = "longhistory"

    def skip(self, spec):
        if spec["window"] < 16:
            return True, f"needs a window of at least 16, got {spec['window']}"
        return False, None

    def fit(self, train, val):
        assert train.window >= 16, "fitted at a window it declined"
        return super().fit(train, val)
'''


def test_an_estimator_that_declines_short_windows_is_checked_at_one_it_accepts(install_plugin, capsys):
    from walkbench.cli import main
    from walkbench.estimators.conformance import base_spec, declined

    install_plugin("wb-longhistory", {"wb_longhistory.py": LONG_HISTORY}, {"longhistory": "wb_longhistory:LongHistory"})
    cls = registry.load("longhistory")
    assert base_spec(cls)["window"] == 30
    assert declined(cls)[0] == "window=3 (needs a window of at least 16, got 3)"
    assert main(["check-estimator", "longhistory"]) == 0
    out = capsys.readouterr().out
    assert "  declined: window=1 (needs a window of at least 16, got 1)" in out
    assert "  declined: window=15 (needs a window of at least 16, got 15)" in out
    assert "checks passed, 4 spec(s) declined" in out


def test_an_estimator_that_accepts_no_candidate_spec_is_one_line_and_exit_2(install_plugin, capsys):
    from walkbench.cli import main

    source = LONG_HISTORY.replace("< 16", "< 1000").replace('"longhistory"', '"picky"')
    install_plugin("wb-picky", {"wb_picky.py": source}, {"picky": "wb_picky:LongHistory"})
    assert main(["check-estimator", "picky"]) == 2
    captured = capsys.readouterr()
    [line] = captured.err.strip().splitlines()
    assert "declines every spec" in line and "window=30 (needs a window of at least 16, got 30)" in line
    assert "ok" not in captured.out


class _Constant:
    """A streamer that ignores the walk: its estimates are not ``predict``'s."""

    def __init__(self, mode, n_targets, value):
        self.mode, self.n_targets, self.value = mode, n_targets, value

    def reset(self):
        pass

    def update(self, sample):
        from walkbench.estimators.stream import Estimate

        return Estimate(np.full(self.n_targets, self.value), None)


def _mean_with(**members):
    from walkbench.estimators.mean import Mean

    return type("Streaming", (Mean,), {"name": "streaming", **members})


@pytest.mark.parametrize(
    "members, check, message",
    [
        # an exact mode of its own that is not predict's ring buffer
        (
            {"stream": lambda self, mode="exact": _Constant(mode, self.input_shape_.n_targets, 0.0)},
            "check_stream_exact_equals_predict",
            "bit for bit|before the first full window|batched",
        ),
        # a stateful mode that answers NaN
        (
            {
                "stream_modes": ("exact", "stateful"),
                "_stream": lambda self, mode: _Constant(mode, self.input_shape_.n_targets, np.nan),
            },
            "check_stream_modes",
            "stateful: sample 0: a non-finite estimate",
        ),
        # a mode the streaming interface does not know
        ({"stream_modes": ("exact", "fast")}, "check_stream_modes", "stream_modes lists \\['fast'\\]"),
    ],
)
def test_a_broken_streamer_fails_its_check(members, check, message):
    from walkbench.check import make_data
    from walkbench.estimators.conformance import check_estimator

    cls = _mean_with(**members)
    chosen = tuple(c for c in CHECKS if c.__name__ == check)
    with pytest.raises(AssertionError, match=message):
        check_estimator(cls, make_data, checks=chosen)


def test_a_model_that_forgets_its_input_shape_on_load_fails():
    from walkbench.check import make_data
    from walkbench.estimators.conformance import check_estimator, check_stream_after_save_load
    from walkbench.estimators.mean import Mean

    def load(cls, folder):
        estimator = Mean.load.__func__(cls, folder)
        estimator.input_shape_ = estimator.input_shape_._replace(window=estimator.input_shape_.window + 1)
        return estimator

    cls = _mean_with(load=classmethod(load))
    with pytest.raises(AssertionError, match="input_shape_ must survive save and load"):
        check_estimator(cls, make_data, checks=(check_stream_after_save_load,))
