"""The base class's persistence: what an estimator returns from ``_save_state`` is written as strict JSON."""

import json

import numpy as np

from walkbench.estimators.base import BaseEstimator


class _Constant(BaseEstimator):
    name = "constant"

    def __init__(self, *, value: float = 0.5):
        self.value = value

    def fit(self, train, val):
        self.fitted_ = True
        return self

    def predict(self, X, return_std=False):
        return np.full((len(X), 1), self.value)

    def _save_state(self, folder):
        # The declared defaults, never set by fit: the read-only history_ and a None loss.
        return {"history": self.history_, "best": self.best_val_loss_, "spread": float("nan")}

    def _load_state(self, folder, state):
        self.state_ = state


def test_the_declared_defaults_save_and_load_as_strict_json(tmp_path):
    _Constant().fit(None, None).save(tmp_path)
    text = (tmp_path / "estimator.json").read_text()
    document = json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(AssertionError(c)))
    assert document["state"] == {"history": {}, "best": None, "spread": None}
    assert _Constant.load(tmp_path).state_["history"] == {}
