"""The checks every registered estimator passes, built-in or plugin (cf. scikit-learn's ``check_estimator``).

``check_estimator(cls, make_data)`` runs every check and raises ``AssertionError`` naming the first
that fails. ``make_data(window, features, targets) -> (train, val)`` supplies window sets; the
harness passes a tiny real dataset (``walkbench.check``), so a plugin is checked on the data it
will meet. Each check uses the estimator's ``test_params()`` so the whole suite takes seconds.

The checks run at a spec the estimator accepts: the first of ``CANDIDATE_WINDOWS`` that its
``skip`` does not decline (an estimator that needs a long history is checked at a long window), and
the feature and target variants at that window. ``declined(cls)`` lists what it declined, with the
reasons; ``NoAcceptedSpec`` is raised when it accepts none of the candidates.

``fit`` is called as the harness calls it, through ``fit_estimator`` with a progress factory like the
harness's (so a ``fit`` that takes ``progress`` is exercised with one, and a ``fit(train, val)``
without it still passes), and what the runner reads after ``fit`` is checked against its declared
types: ``fitted_``, ``history_``, ``best_val_loss_``, ``n_params_`` and ``n_params_counting``.

Streaming (``walkbench.estimators.stream``) comes with the contract: ``stream("exact")`` over whole walks is
``predict`` on the same windows, every mode of ``stream_modes`` answers finite estimates, and a
loaded model streams as the saved one.
"""

from __future__ import annotations

import inspect
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .base import BaseEstimator, NotFittedError, contract_problems, fit_estimator
from .stream import aligned_copy

SPEC_DEFAULTS = {"window": 3, "width": 8, "features": "all", "targets": "both"}
#: Windows tried in order for the spec the checks run at (the first one ``skip`` accepts).
CANDIDATE_WINDOWS = (3, 7, 15, 30)
#: Variants fitted by ``check_windows_features_and_targets``: windows as given, the rest at the base window.
VARIANTS = (
    {"window": 1},
    {"window": 7},
    {"features": "state"},
    {"features": "forces"},
    {"targets": "slope"},
    {"targets": "compliance"},
)


class NoAcceptedSpec(ValueError):
    """The estimator's ``skip`` declines every candidate spec: there is nothing to check it on."""


def _skip(cls, spec: dict) -> tuple[bool, str | None]:
    skipped, reason = _make(cls).skip(dict(spec))
    return bool(skipped), reason


def _spec_text(overrides: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in overrides.items())


def base_spec(cls) -> dict:
    """The spec the checks run at: the defaults at the first candidate window ``skip`` accepts."""
    reasons = []
    for window in CANDIDATE_WINDOWS:
        spec = {**SPEC_DEFAULTS, "window": window}
        skipped, reason = _skip(cls, spec)
        if not skipped:
            return spec
        reasons.append(f"window={window} ({reason or 'no reason given'})")
    raise NoAcceptedSpec(
        f"{cls.__name__} declines every spec the conformance suite can check it at: {'; '.join(reasons)}"
    )


def declined(cls) -> list[str]:
    """The candidate windows and variants ``skip`` declines, as ``"window=1 (reason)"``."""
    base = base_spec(cls)
    out = [
        f"window={w} ({_skip(cls, {**SPEC_DEFAULTS, 'window': w})[1] or 'no reason given'})"
        for w in CANDIDATE_WINDOWS
        if w < base["window"]
    ]
    for overrides in VARIANTS:
        spec = _spec(cls, **overrides)
        if spec["window"] in CANDIDATE_WINDOWS and spec["window"] < base["window"]:
            continue  # listed above
        skipped, reason = _skip(cls, spec)
        if skipped:
            out.append(f"{_spec_text(overrides)} ({reason or 'no reason given'})")
    return out


def _spec(cls, **overrides) -> dict:
    """The base spec with ``overrides``."""
    return {**base_spec(cls), **overrides}


def _make(cls, seed: int = 0, **extra):
    params = dict(cls.test_params())
    params.update(extra)
    if "seed" in cls.param_names():
        params["seed"] = seed
    return cls(**params)


class _QuietBar:
    """A progress bar like the harness's, drawing nothing: it counts what it is told."""

    def __init__(self) -> None:
        self.updates = 0
        self.closed = False

    def update(self, n: int = 1) -> None:
        self.updates += n

    def set_postfix(self, **values: Any) -> None:
        pass

    def close(self) -> None:
        self.closed = True


def _quiet_progress(total: int, desc: str, unit: str) -> _QuietBar:
    assert isinstance(total, int) and total >= 0, f"progress(total, desc, unit): total must be a count, got {total!r}"
    assert isinstance(desc, str) and isinstance(unit, str), "progress(total, desc, unit): desc and unit are strings"
    return _QuietBar()


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _as_float(value: Any) -> float | None:
    """``float(value)`` where the runner can read it so (a 0-d array or tensor too), else None."""
    if isinstance(value, bool):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _check_declared_state(estimator: BaseEstimator) -> None:
    """What the runner reads after ``fit`` has the types ``BaseEstimator`` declares."""
    assert estimator.fitted_, "fit must set fitted_ = True"
    history = estimator.history_
    assert isinstance(history, Mapping), f"history_ must be a mapping, got {type(history).__name__}"
    for key in ("train_loss", "val_loss", "train_seconds"):
        if key in history:
            values = history[key]
            assert isinstance(values, (list, tuple, np.ndarray)), f"history_[{key!r}] must be a list of floats"
            assert all(_is_number(v) for v in values), f"history_[{key!r}] must hold numbers"
    if "best_epoch" in history:
        epoch = history["best_epoch"]
        assert isinstance(epoch, (int, np.integer)) and epoch >= 1, f"history_['best_epoch'] is 1-based, got {epoch!r}"
    best = estimator.best_val_loss_
    assert best is None or _as_float(best) is not None, f"best_val_loss_ must be None or a number, got {best!r}"
    n_params = estimator.n_params_
    assert n_params is None or (isinstance(n_params, (int, np.integer)) and n_params >= 0), (
        f"n_params_ must be None or a count, got {n_params!r}"
    )
    counting = type(estimator).n_params_counting
    assert counting is None or (isinstance(counting, str) and counting), (
        f"n_params_counting must be None or a sentence, got {counting!r}"
    )
    from .uncertainty import SigmaModel

    sigma = estimator.sigma_
    assert sigma is None or isinstance(sigma, SigmaModel), (
        "sigma_ is the calibrated sigma (walkbench.estimators.uncertainty.SigmaModel) or None, "
        f"got {type(sigma).__name__}"
    )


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
    train, _ = make_data(**_spec(cls))
    try:
        _make(cls).predict(train.X[np.arange(2)])
    except NotFittedError:
        return
    except Exception as exc:  # noqa: BLE001 - a clear error of another type is acceptable
        assert str(exc), f"predict before fit raised {type(exc).__name__} with no message"
        return
    raise AssertionError("predict before fit must raise (NotFittedError)")


def check_fit_returns_self_and_output(cls, make_data):
    train, val = make_data(**_spec(cls))
    estimator = _make(cls)
    assert fit_estimator(estimator, train, val, progress=_quiet_progress) is estimator, "fit must return self"
    _check_declared_state(estimator)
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
    train, val = make_data(**_spec(cls))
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
    train, val = make_data(**_spec(cls))
    estimator = _make(cls).fit(train, val)
    folder = Path(tempfile.mkdtemp(prefix="walkbench-check-"))
    try:
        estimator.save(folder)
        assert not list(folder.glob("*.pkl")) and not list(folder.glob("*.pickle")), "no pickles"
        again = cls.load(folder)
        assert np.allclose(again.predict(train.X), estimator.predict(train.X), atol=1e-6), (
            "a loaded model must predict as the saved one"
        )
        sigma = _sigma_or_none(estimator, train.X)
        if sigma is not None:  # a model with a sigma keeps it
            loaded = _sigma_or_none(again, train.X)
            assert loaded is not None and np.allclose(loaded, sigma, rtol=1e-6, atol=1e-9), (
                "a loaded model must give the saved one's predictive sigma"
            )
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _sigma_or_none(estimator, X):
    from .calling import predict_with_sigma

    return predict_with_sigma(estimator, X)[1]


def check_windows_features_and_targets(cls, make_data):
    """Windows 1 and 7 and every feature group and target choice (at the base window) it does not skip."""
    for overrides in VARIANTS:
        spec = _spec(cls, **overrides)
        estimator = _make(cls)
        skipped, reason = estimator.skip(spec)
        if skipped:
            assert reason, f"skip({spec}) must give a reason"
            continue
        train, val = make_data(**spec)
        out = np.asarray(estimator.fit(train, val).predict(train.X))
        assert out.shape == (len(train), train.n_targets), f"{overrides}: predict gave shape {out.shape}"
        assert np.isfinite(out).all(), f"{overrides}: non-finite predictions"


def _fitted(cls, make_data) -> tuple[BaseEstimator, Any]:
    """A fitted estimator at the base spec, fitted as the harness fits it (``input_shape_`` recorded),
    and its training set."""
    train, val = make_data(**_spec(cls))
    return fit_estimator(_make(cls), train, val), train


def _walks(train, most: int = 2) -> list[np.ndarray]:
    """The first ``most`` walks of ``train``, each ``(n, n_features)``: what a streamer meets."""
    starts = train.walk_starts
    return [train.features[a:b] for a, b in list(zip(starts[:-1], starts[1:]))[:most] if b > a]


def _streamed(streamer, walk: np.ndarray) -> list:
    streamer.reset()
    return [streamer.update(sample) for sample in walk]


def check_stream_exact_equals_predict(cls, make_data):
    """``stream("exact")`` over whole walks is ``predict`` on the same windows: one at a time, each
    window at the streamer's alignment (``walkbench.estimators.stream.ALIGNMENT``), bit for bit; one at a
    time where the window lies in the walk, and batched, within 1e-5 (a product's last bits may
    depend on its operand's address and the batch's size); NaN until the window fills; ``reset``
    starts over."""
    estimator, train = _fitted(cls, make_data)
    window = train.window
    streamer = estimator.stream("exact")
    assert streamer.mode == "exact", f"stream('exact') gave a streamer of mode {streamer.mode!r}"
    for walk in _walks(train):
        out = _streamed(streamer, walk)
        for k, estimate in enumerate(out[: window - 1]):
            assert np.isnan(estimate.mean).all(), f"sample {k}: an estimate before the first full window"
        if len(walk) < window:
            continue
        windows = np.lib.stride_tricks.sliding_window_view(walk, window, axis=0).transpose(0, 2, 1)
        batched = np.asarray(estimator.predict(np.ascontiguousarray(windows)), dtype=np.float64)
        streamed = np.array([e.mean for e in out[window - 1 :]])
        assert streamed.shape == batched.shape, f"streamed {streamed.shape} against predict's {batched.shape}"
        assert np.allclose(streamed, batched, rtol=0, atol=1e-5), (
            f"exact streaming differs from batched predict by {np.abs(streamed - batched).max():.3g}"
        )
        for k in range(window - 1, len(walk)):
            sliced = walk[None, k - window + 1 : k + 1]
            single = np.asarray(estimator.predict(aligned_copy(sliced)), dtype=np.float64)[0]
            assert np.array_equal(out[k].mean, single), (
                f"sample {k}: exact streaming is not predict on the aligned window bit for bit"
            )
            in_place = np.asarray(estimator.predict(sliced), dtype=np.float64)[0]
            assert np.allclose(in_place, single, rtol=0, atol=1e-5), (
                f"sample {k}: predict on a window where it lies in the walk differs from the same window"
                f" aligned by {np.abs(in_place - single).max():.3g}"
            )
        again = _streamed(streamer, walk[: window + 2])
        assert all(np.array_equal(a.mean, b.mean, equal_nan=True) for a, b in zip(again, out)), (
            "reset() must start the walk over"
        )


def check_stream_modes(cls, make_data):
    """Every mode of ``stream_modes`` (and ``exact``) gives finite ``(n_targets,)`` estimates from its first
    full window (``exact``) or sample (the others), sigma ``None`` or the same shape and >= 0; an
    unknown mode is a ``ValueError``."""
    from .stream import MODES

    estimator, train = _fitted(cls, make_data)
    modes = tuple(dict.fromkeys(("exact", *cls.stream_modes)))
    unknown = [m for m in modes if m not in MODES]
    assert not unknown, f"stream_modes lists {unknown}; the modes are {', '.join(MODES)}"
    for mode in modes:
        streamer = estimator.stream(mode)
        first = train.window - 1 if mode == "exact" else 0
        for walk in _walks(train):
            for k, estimate in enumerate(_streamed(streamer, walk)[first:], start=first):
                mean, std = np.asarray(estimate.mean), estimate.sigma
                assert mean.shape == (train.n_targets,), f"{mode}: sample {k}: mean of shape {mean.shape}"
                assert np.isfinite(mean).all(), f"{mode}: sample {k}: a non-finite estimate"
                if std is not None:
                    std = np.asarray(std)
                    assert std.shape == mean.shape, f"{mode}: sample {k}: std of shape {std.shape}"
                    assert np.isfinite(std).all() and (std >= 0).all(), f"{mode}: sample {k}: sigma must be >= 0"
    try:
        estimator.stream("no-such-mode")
    except ValueError:
        pass
    else:
        raise AssertionError("stream() of an unknown mode must raise ValueError")


def check_stream_after_save_load(cls, make_data):
    """A saved and loaded model knows its input shape and streams the same numbers in every mode."""
    estimator, train = _fitted(cls, make_data)
    folder = Path(tempfile.mkdtemp(prefix="walkbench-check-"))
    try:
        estimator.save(folder)
        again = cls.load(folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    assert again.input_shape_ == estimator.input_shape_, (
        f"input_shape_ must survive save and load: {again.input_shape_} != {estimator.input_shape_}"
    )
    walk = _walks(train, most=1)[0]
    for mode in dict.fromkeys(("exact", *cls.stream_modes)):
        for a, b in zip(_streamed(estimator.stream(mode), walk), _streamed(again.stream(mode), walk)):
            assert np.allclose(a.mean, b.mean, atol=1e-6, equal_nan=True), f"{mode}: a loaded model streams otherwise"
            assert (a.sigma is None) == (b.sigma is None), f"{mode}: a loaded model's sigma differs"
            if a.sigma is not None:
                assert np.allclose(a.sigma, b.sigma, atol=1e-6, equal_nan=True), (
                    f"{mode}: a loaded model's sigma differs"
                )


CHECKS = (
    check_init_stores_params,
    check_get_params_round_trip,
    check_predict_before_fit_raises,
    check_fit_returns_self_and_output,
    check_same_seed_same_predictions,
    check_save_load_round_trip,
    check_windows_features_and_targets,
    check_stream_exact_equals_predict,
    check_stream_modes,
    check_stream_after_save_load,
)


def check_estimator(cls, make_data, *, checks=CHECKS) -> list[str]:
    """Run the checks on an estimator class; return their names (raise on the first failure)."""
    problems = contract_problems(cls)
    assert not problems, f"{getattr(cls, '__name__', cls)!r} is not an estimator: {'; '.join(problems)}"
    base_spec(cls)  # NoAcceptedSpec before any check when it accepts nothing
    passed = []
    for check in checks:
        try:
            check(cls, make_data)
        except AssertionError as exc:
            raise AssertionError(f"{cls.__name__}: {check.__name__}: {exc}") from exc
        passed.append(check.__name__)
    return passed
