"""The checks every registered estimator passes, built-in or plugin (cf. scikit-learn's ``check_estimator``).

``check_estimator(cls, make_data)`` runs every check and raises ``AssertionError`` naming the first
that fails. ``make_data(window, features, targets) -> (train, val)`` supplies window sets; the
harness passes a tiny real dataset (``benchmarks.check``), so a plugin is checked on the data it
will meet. Each check uses the estimator's ``test_params()`` so the whole suite takes seconds.
"""
from __future__ import annotations

import inspect
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .base import BaseEstimator, NotFittedError

SPEC_DEFAULTS = {"window": 3, "width": 8, "features": "all", "targets": "both"}


def _spec(**overrides) -> dict:
    spec = dict(SPEC_DEFAULTS)
    spec.update(overrides)
    return spec


def _make(cls, seed: int = 0, **extra):
    params = dict(cls.test_params())
    params.update(extra)
    if "seed" in cls._param_names():
        params["seed"] = seed
    return cls(**params)


def check_init_stores_params(cls, make_data):
    estimator = _make(cls)
    params = estimator.get_params()
    signature = inspect.signature(cls.__init__)
    expected = {name: p.default for name, p in signature.parameters.items() if name != "self"}
    expected.update(cls.test_params())
    if "seed" in expected:
        expected["seed"] = 0
    assert params == expected, f"__init__ must store its arguments as given: {params} != {expected}"
    learned = [k for k in vars(estimator) if k.endswith("_")]
    assert not learned, f"__init__ sets learned attributes {learned}; only fit() may"


def check_predict_before_fit_raises(cls, make_data):
    train, _ = make_data(**_spec())
    try:
        _make(cls).predict(train.X[np.arange(2)])
    except NotFittedError:
        return
    except Exception as exc:  # noqa: BLE001 - a clear error of another type is acceptable
        assert str(exc), f"predict before fit raised {type(exc).__name__} with no message"
        return
    raise AssertionError("predict before fit must raise (NotFittedError)")


def check_fit_returns_self_and_output(cls, make_data):
    train, val = make_data(**_spec())
    estimator = _make(cls)
    assert estimator.fit(train, val) is estimator, "fit must return self"
    out = np.asarray(estimator.predict(train.X))
    assert out.shape == (len(train), train.n_targets), f"predict gave shape {out.shape}"
    assert np.isfinite(out).all(), "predict gave non-finite values"
    single = np.asarray(estimator.predict(np.asarray(train.X[0])))
    assert single.shape == (1, train.n_targets), f"one (window, features) array gave shape {single.shape}"
    assert np.allclose(single[0], out[0], atol=1e-5), "a single window must predict as in a batch"
    try:
        mean, std = estimator.predict(train.X, return_std=True)
    except NotImplementedError:
        return
    assert np.shape(mean) == out.shape and np.shape(std) == out.shape, "return_std shapes"
    assert np.all(np.asarray(std) >= 0) and np.isfinite(std).all(), "sigma must be finite and >= 0"


def check_same_seed_same_predictions(cls, make_data):
    train, val = make_data(**_spec())
    first = _make(cls, seed=3).fit(train, val).predict(train.X)
    second = _make(cls, seed=3).fit(train, val).predict(train.X)
    assert np.array_equal(first, second), "the same seed must give the same predictions"


def check_get_params_round_trip(cls, make_data):
    estimator = _make(cls)
    clone = cls(**estimator.get_params())
    assert clone.get_params() == estimator.get_params(), "get_params must rebuild an equal estimator"
    clone.set_params(**{k: v for k, v in estimator.get_params().items()})
    try:
        clone.set_params(no_such_parameter=1)
    except ValueError:
        pass
    else:
        raise AssertionError("set_params must refuse an unknown parameter")


def check_save_load_round_trip(cls, make_data):
    train, val = make_data(**_spec())
    estimator = _make(cls).fit(train, val)
    folder = Path(tempfile.mkdtemp(prefix="walkbench-check-"))
    try:
        estimator.save(folder)
        assert not list(folder.glob("*.pkl")) and not list(folder.glob("*.pickle")), "no pickles"
        again = cls.load(folder)
        assert np.allclose(again.predict(train.X), estimator.predict(train.X), atol=1e-6), \
            "a loaded model must predict as the saved one"
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def check_windows_features_and_targets(cls, make_data):
    """Every window length >= 1 and every feature group and target choice it does not skip."""
    for overrides in ({"window": 1}, {"window": 7}, {"features": "state"}, {"features": "forces"},
                      {"targets": "slope"}, {"targets": "compliance"}):
        spec = _spec(**overrides)
        estimator = _make(cls)
        skipped, reason = estimator.skip(spec)
        if skipped:
            assert reason, f"skip({spec}) must give a reason"
            continue
        train, val = make_data(**spec)
        out = np.asarray(estimator.fit(train, val).predict(train.X))
        assert out.shape == (len(train), train.n_targets), f"{overrides}: predict gave shape {out.shape}"
        assert np.isfinite(out).all(), f"{overrides}: non-finite predictions"


CHECKS = (check_init_stores_params, check_get_params_round_trip, check_predict_before_fit_raises,
          check_fit_returns_self_and_output, check_same_seed_same_predictions, check_save_load_round_trip,
          check_windows_features_and_targets)


def check_estimator(cls, make_data, *, checks=CHECKS) -> list[str]:
    """Run the checks on an estimator class; return their names (raise on the first failure)."""
    assert isinstance(cls, type) and issubclass(cls, BaseEstimator), \
        f"{cls!r} must subclass estimators.base.BaseEstimator"
    assert cls.name, f"{cls.__name__} needs a class attribute `name`"
    passed = []
    for check in checks:
        try:
            check(cls, make_data)
        except AssertionError as exc:
            raise AssertionError(f"{cls.__name__}: {check.__name__}: {exc}") from exc
        passed.append(check.__name__)
    return passed
