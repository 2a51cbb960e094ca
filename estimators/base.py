"""The estimator interface, in the spirit of scikit-learn's ``BaseEstimator``.

An estimator keeps its hyperparameters as keyword-only ``__init__`` arguments, stored as given;
``fit(train, val, *, progress=False)`` does the work and returns ``self``; learned state ends in ``_``.
``predict(X)`` returns ``(n, n_targets)`` for the last step of each window, in normalised units;
``predict(X, return_std=True)`` also returns a predictive sigma where the estimator has one.

What the harness hands an estimator is described by ``spec``: a mapping with at least ``window``,
``width``, ``features`` (``all``, ``state``, ``forces``) and ``targets`` (``both``, ``slope``,
``compliance``). ``skip(spec)`` declines a combination the estimator cannot do, with a reason.
The run flags ``width``, ``epochs``, ``patience`` and ``threads`` set the hyperparameter of the same
name where the estimator has one (``param_names``); a flag it has no parameter for is recorded as not
applicable. Another flag that does not concern it (``window`` or ``features`` for the mean) is listed
in ``ignores``.

Everything the harness reads from an estimator is declared on ``BaseEstimator`` below, with its
default: ``name``, ``ignores``, ``trains_in_epochs``, ``n_params_counting``, ``fitted_``,
``history_``, ``best_val_loss_``, ``sigma_`` (the calibrated predictive sigma, ``walkbench.estimators.uncertainty``),
``n_params_``, ``param_names``, ``skip``, ``test_params`` /
``quick_params``; the harness fits through ``fit_estimator``, which passes ``progress`` only to a
``fit`` that takes it and records ``input_shape_``. Online use goes through ``stream(mode)``
(``walkbench.estimators.stream``): ``exact`` for every estimator, ``stateful`` where one has a recursive form;
``stream_modes`` lists the modes it is meant to run online in. The full contract for plugin authors
is ``docs/plugins.md``.
"""

from __future__ import annotations

import collections.abc
import inspect
import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeVar

import numpy as np

from .shape import InputShape

if TYPE_CHECKING:
    from .novelty import NoveltyModel
    from .stream import Streamer
    from .uncertainty import SigmaModel
    from .windows import Windows, WindowSet

E = TypeVar("E", bound="BaseEstimator")


class ProgressBar(Protocol):
    """What the harness's ``progress(total, desc, unit)`` returns (a tqdm bar, or plain lines)."""

    def update(self, n: int = 1) -> object: ...

    def set_postfix(self, **values: Any) -> object: ...

    def close(self) -> object: ...


#: ``fit``'s ``progress``: ``False`` (stay quiet), ``True`` (draw your own bar on stderr), or the
#: harness's factory ``progress(total, desc, unit) -> ProgressBar``.
Progress = bool | Callable[[int, str, str], ProgressBar]


class NotFittedError(RuntimeError):
    """``predict`` or ``save`` was called before ``fit``."""


class BaseEstimator:
    """Shared plumbing: parameters, the fitted check, saving and loading."""

    #: The registry name (``bench run --estimator NAME``).
    name: ClassVar[str] = ""
    #: Spec flags that do not concern this estimator; recorded as not applicable, never skipped.
    ignores: ClassVar[tuple[str, ...]] = ()
    #: Whether it trains in epochs (then ``history_`` holds per-epoch losses).
    trains_in_epochs: ClassVar[bool] = False
    #: How ``n_params_`` counts, written beside it into ``metrics.json`` (``None``: nothing to say).
    n_params_counting: ClassVar[str | None] = None
    #: Ranges of hyperparameter values, beyond their ``__init__`` annotations: name -> (predicate,
    #: what the value must be). Checked by ``validate_params`` before any work; subclasses add to it.
    param_checks: ClassVar[dict[str, tuple[Callable[[Any], bool], str]]] = {}
    #: The modes it runs online in (``bench run`` measures each; see ``walkbench.estimators.stream``).
    stream_modes: ClassVar[tuple[str, ...]] = ("exact",)

    # -- learned state the harness reads after ``fit`` (class-level defaults until fit sets them) --
    #: ``fit`` sets it to ``True``; ``predict`` and ``save`` refuse to run before.
    fitted_: bool = False
    #: What training recorded, read by the runner into ``metrics.json``: ``train_loss`` and
    #: ``val_loss`` (one float an epoch), ``best_epoch`` (1-based int) and ``train_seconds`` (one
    #: float an epoch). Every key is optional; an estimator that does not train in epochs leaves it empty.
    history_: Mapping[str, Any] = MappingProxyType({})
    #: The lowest validation loss seen while training (MSE summed over targets, normalised units).
    #: ``None``: the runner computes the validation loss of the last step itself and selects on that.
    best_val_loss_: float | None = None
    #: What it was fitted on (window, features, targets): set by ``fit_estimator`` (or ``fit``),
    #: saved and loaded with the model; ``stream`` sizes its buffer by it.
    input_shape_: InputShape | None = None
    #: The predictive sigma calibrated on validation walks (``walkbench.estimators.uncertainty``); ``None``:
    #: the estimator has none of its own making (``save`` and ``load`` keep it).
    sigma_: SigmaModel | None = None
    #: The widening of that sigma by the input's novelty (``walkbench.estimators.novelty``); ``None``:
    #: none (the default; ``save`` and ``load`` keep it).
    novelty_: NoveltyModel | None = None

    # -- parameters -------------------------------------------------------------------------
    @classmethod
    def param_names(cls) -> list[str]:
        """The hyperparameters, sorted: the keyword-only arguments of ``__init__`` (``TypeError`` for
        one that is not keyword-only)."""
        signature = inspect.signature(cls.__init__)
        names = []
        for p in signature.parameters.values():
            if p.name == "self":
                continue
            if p.kind is not p.KEYWORD_ONLY:
                raise TypeError(f"{cls.__name__}.__init__ takes its hyperparameters keyword-only; {p.name!r} is not")
            names.append(p.name)
        return sorted(names)

    @classmethod
    def _param_names(cls) -> list[str]:
        """The earlier, private spelling of ``param_names``, kept for plugins that call it."""
        return cls.param_names()

    @classmethod
    def validate_params(cls, params: dict[str, Any]) -> None:
        """Raise ``InvalidParameter`` (a ``ValueError``) naming the first value of ``params`` of the
        wrong type (by the ``__init__`` annotations) or out of its ``param_checks`` range."""
        from .params import validate

        validate(cls, params)

    def get_params(self) -> dict[str, Any]:
        """Every hyperparameter, as given to ``__init__``."""
        return {name: getattr(self, name) for name in self.param_names()}

    def set_params(self: E, **params: Any) -> E:
        """Set hyperparameters by name (``ValueError`` for a name ``__init__`` does not take)."""
        valid = set(self.param_names())
        for key, value in params.items():
            if key not in valid:
                raise ValueError(f"{type(self).__name__} has no parameter {key!r}; it has: {', '.join(sorted(valid))}")
            setattr(self, key, value)
        return self

    @classmethod
    def test_params(cls) -> dict[str, Any]:
        """Hyperparameters for a tiny, fast run (the conformance suite and the tests use them)."""
        return {}

    @classmethod
    def quick_params(cls) -> dict[str, Any]:
        """Hyperparameters the ``quick`` profile uses: a first look in seconds, not a result."""
        return cls.test_params()

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # -- the contract -----------------------------------------------------------------------
    def skip(self, spec: Mapping[str, Any]) -> tuple[bool, str | None]:
        """Whether to decline ``spec`` (and why). By default every combination is taken."""
        return False, None

    def fit(self: E, train: WindowSet, val: WindowSet, *, progress: Progress = False) -> E:
        """Learn from ``train`` (select or stop on ``val``); set ``fitted_``; return ``self``.

        A plugin's ``fit`` may leave ``progress`` out (``fit(self, train, val)``): the harness calls
        ``fit_estimator``, which passes it only to a ``fit`` that takes it."""
        raise NotImplementedError

    def predict(self, X: Windows, return_std: bool = False) -> Any:
        """``(n, n_targets)`` normalised predictions for the last step of each window of ``X``;
        with ``return_std``, ``(mean, std)`` (``NotImplementedError`` where there is no sigma)."""
        raise NotImplementedError

    @property
    def n_params_(self) -> int | None:
        """Trainable parameter count; ``None`` where the notion means nothing."""
        return None

    # -- online -----------------------------------------------------------------------------
    def stream(self, mode: str = "exact") -> Streamer:
        """A streamer that takes one z-scored sample at a time (``walkbench.estimators.stream``).

        ``exact`` works for every fitted estimator; another mode must be in ``stream_modes``."""
        from .stream import MODES, WindowStreamer

        self._check_fitted()
        if mode != "exact" and mode not in self.stream_modes:
            offered = ", ".join(dict.fromkeys(("exact", *self.stream_modes)))
            known = "" if mode in MODES else f" (modes are {', '.join(MODES)})"
            raise ValueError(f"{type(self).__name__} has no {mode!r} mode{known}; it has: {offered}")
        if self.input_shape_ is None:
            raise ValueError(
                f"this {type(self).__name__} does not know the shape it was fitted on: fit it through "
                "walkbench.estimators.base.fit_estimator (the harness does) or set input_shape_"
            )
        if mode == "exact":
            return WindowStreamer(self, InputShape(*self.input_shape_))
        streamer = self._stream(mode)
        sigma = self._calibration()
        if sigma is not None:
            from .stream import SigmaStreamer

            # predict's calibration (and widening), a sample at a time
            return SigmaStreamer(streamer, sigma, self.novelty_, window=self.input_shape_.window)
        return streamer

    def _stream(self, mode: str) -> Streamer:
        """The streamer of a mode of ``stream_modes`` other than ``exact`` (subclasses that list one)."""
        raise NotImplementedError(f"{type(self).__name__} lists {mode!r} in stream_modes but does not define it")

    def _sigma(self, mean: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
        """The calibrated sigma of predictions ``mean`` (``base``: the estimator's own sigma), for
        ``predict(X, return_std=True)``; ``NotImplementedError`` for a model fitted without one."""
        sigma = self._calibration()
        if sigma is None:
            raise NotImplementedError(f"this {type(self).__name__} has no predictive sigma (it was fitted without one)")
        return sigma(mean, base)

    def _widen(self, sigma: np.ndarray, X: Windows) -> np.ndarray:
        """``sigma`` of the windows ``X``, widened by their novelty where ``novelty_`` is fitted."""
        return sigma if self.novelty_ is None else self.novelty_.widen(sigma, X)

    def _fit_novelty(self, train: WindowSet, val: WindowSet, seed: int = 0) -> None:
        """Fit ``novelty_`` to this fitted, calibrated estimator (``walkbench.estimators.novelty``)."""
        from .novelty import fit_novelty

        self.novelty_ = None  # fitted on the calibrated sigma alone
        self.novelty_ = fit_novelty(train, val, lambda X: self.predict(X, return_std=True), seed=seed)

    def _calibration(self) -> SigmaModel | None:
        """``sigma_`` where it is a ``SigmaModel`` (a subclass may use the name for something of its own)."""
        from .uncertainty import SigmaModel

        return self.sigma_ if isinstance(self.sigma_, SigmaModel) else None

    def _check_fitted(self) -> None:
        if not self.fitted_:
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet: call fit(train, val) first")

    # -- persistence (JSON + npz; never a pickle) ----------------------------------------------
    def save(self, folder: str | os.PathLike[str]) -> Path:
        """Write the fitted model into ``folder``: ``estimator.json`` and the arrays it needs."""
        self._check_fitted()
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        state = self._save_state(folder)
        doc = {
            "name": self.name,
            "class": f"{type(self).__module__}:{type(self).__qualname__}",
            "params": _jsonable(self.get_params()),
            "state": _jsonable(state),
        }
        if self.input_shape_ is not None:
            doc["input"] = dict(InputShape(*self.input_shape_)._asdict())
        sigma = self._calibration()
        if sigma is not None:
            doc["sigma"] = sigma.to_document()
        if self.novelty_ is not None:
            doc["novelty"] = self.novelty_.to_document()
        # Strict JSON: a non-finite float (a loss that diverged) is written as null, never NaN.
        (folder / "estimator.json").write_text(json.dumps(doc, indent=1, allow_nan=False))
        return folder

    @classmethod
    def load(cls: type[E], folder: str | os.PathLike[str]) -> E:
        """The estimator ``save`` wrote into ``folder``, fitted (``ValueError`` for a file that does not hold one)."""
        folder = Path(folder)
        doc = json.loads((folder / "estimator.json").read_text())
        if (
            not isinstance(doc, dict)
            or not isinstance(doc.get("params"), dict)
            or not isinstance(doc.get("state", {}), dict)
        ):
            raise ValueError("estimator.json must hold 'params' and 'state' tables")
        if doc.get("name") not in (None, cls.name):
            raise ValueError(f"estimator.json holds a {doc.get('name')!r} model, not {cls.name!r}")
        params = {k: tuple(v) if isinstance(v, list) else v for k, v in doc["params"].items()}
        unknown = sorted(set(params) - set(cls.param_names()))
        if unknown:
            raise ValueError(f"estimator.json names unknown parameter(s) {', '.join(unknown)}")
        cls.validate_params(params)
        estimator = cls(**params)
        estimator._load_state(folder, doc.get("state", {}))
        recorded = _input_shape(doc.get("input"))
        own = estimator.input_shape_  # where the model's own state records it (the networks' does)
        if recorded is not None and own is not None and tuple(own) != tuple(recorded):
            raise ValueError(f"estimator.json: input {tuple(recorded)} disagrees with the model's state {tuple(own)}")
        estimator.input_shape_ = recorded if recorded is not None else own
        if doc.get("sigma") is not None:
            from .uncertainty import SigmaModel

            sigma = SigmaModel.from_document(doc["sigma"])
            shape = estimator.input_shape_
            if shape is not None and sigma.n_targets != shape.n_targets:
                raise ValueError(f"estimator.json: sigma has {sigma.n_targets} target(s), the model {shape.n_targets}")
            estimator.sigma_ = sigma
        if doc.get("novelty") is not None:
            from .novelty import NoveltyModel

            shape = estimator.input_shape_
            if shape is None or estimator._calibration() is None:
                raise ValueError("estimator.json: novelty needs the model's input shape and its calibrated sigma")
            estimator.novelty_ = NoveltyModel.from_document(doc["novelty"], shape.n_features, shape.n_targets)
        estimator.fitted_ = True
        return estimator

    def _save_state(self, folder: Path) -> dict[str, Any]:
        """Write learned arrays into ``folder``; return small JSON-able state."""
        raise NotImplementedError

    def _load_state(self, folder: Path, state: dict[str, Any]) -> None:
        """Read back what ``_save_state`` wrote (``state``: what it returned)."""
        raise NotImplementedError


class PointEstimator(BaseEstimator):
    """An estimator whose own answer is a point estimate, ``_predict_mean(X)`` ``(n, n_targets)``,
    with a sigma calibrated on validation walks: ``fit`` ends with ``self._calibrate(val)``
    (``walkbench.estimators.uncertainty``), and ``predict(X, return_std=True)`` gives both."""

    def predict(self, X: Windows, return_std: bool = False) -> Any:
        self._check_fitted()
        mean = self._predict_mean(X)
        return (mean, self._widen(self._sigma(mean), X)) if return_std else mean

    def _predict_mean(self, X: Windows) -> np.ndarray:
        """The point estimates of the windows ``X``, before any sigma."""
        raise NotImplementedError

    def _calibrate(self, val: WindowSet) -> None:
        """Fit ``sigma_`` to the errors of ``_predict_mean`` on ``val``'s windows (``fitted_`` is set)."""
        from .uncertainty import calibrate

        self.sigma_ = calibrate(val, lambda X: (self._predict_mean(X), None))


#: What a class must define beyond the base class's placeholders to be used by the harness.
REQUIRED_METHODS = ("fit", "predict", "_save_state", "_load_state")


def contract_problems(cls: object) -> list[str]:
    """What keeps ``cls`` from being an estimator (empty when nothing does), in a few words each."""
    if not isinstance(cls, type):
        return [f"it is a {type(cls).__name__}, not a class"]
    if not issubclass(cls, BaseEstimator):
        return ["it does not subclass walkbench.estimators.base.BaseEstimator"]
    problems = []
    if not isinstance(cls.name, str) or not cls.name:
        problems.append("no class attribute `name`")
    problems += [
        f"no method `{method}`"
        for method in REQUIRED_METHODS
        if getattr(cls, method, None) is getattr(BaseEstimator, method)
    ]
    try:
        cls.param_names()
    except TypeError as exc:
        problems.append(str(exc))
    return problems


def fit_accepts_progress(estimator: BaseEstimator) -> bool:
    """Whether ``estimator.fit`` takes a ``progress`` keyword (it is passed only then).

    ``progress`` is ``False`` (stay quiet), ``True`` (draw your own progress on stderr) or, from the
    harness, a callable ``progress(total, desc, unit)`` returning a bar with ``update(n=1)``,
    ``set_postfix(**values)`` and ``close()``: a tqdm bar on a terminal, plain lines elsewhere.
    """
    try:
        parameters = inspect.signature(estimator.fit).parameters
    except (TypeError, ValueError):
        return False
    return "progress" in parameters


def spec_value(spec: Any, key: str) -> Any:
    """``key`` of what ``skip`` receives: a mapping (the harness's spec dict) or an object with the
    attribute (a ``RunSpec``); ``None`` where it has none."""
    return spec.get(key) if hasattr(spec, "get") else getattr(spec, key, None)


def fit_estimator(estimator: E, train: WindowSet, val: WindowSet, *, progress: Progress = False) -> E:
    """``estimator.fit(train, val, progress=progress)``, leaving ``progress`` out for a ``fit`` that
    does not take it (a plugin written to ``fit(self, train, val)``): how the harness fits. Records
    ``input_shape_`` (what ``stream`` needs) from ``train``."""
    if fit_accepts_progress(estimator):
        fitted = estimator.fit(train, val, progress=progress)
    else:
        fitted = estimator.fit(train, val)
    if all(hasattr(train, key) for key in ("window", "n_features", "n_targets")):
        estimator.input_shape_ = InputShape(train.window, train.n_features, train.n_targets)
    return fitted


def _input_shape(value: Any) -> InputShape | None:
    """``estimator.json``'s ``input`` table as an ``InputShape`` (``None`` for a model saved without one)."""
    if value is None:
        return None
    if not isinstance(value, dict) or sorted(value) != sorted(InputShape._fields):
        raise ValueError(f"estimator.json: input must name {', '.join(InputShape._fields)}, got {value!r}")
    if not all(isinstance(value[k], int) and not isinstance(value[k], bool) and value[k] >= 1 for k in value):
        raise ValueError(f"estimator.json: input must hold positive whole numbers, got {value!r}")
    return InputShape(**value)


def save_arrays(path: Path, **arrays: Any) -> None:
    """Write ``arrays`` into one npz (plain arrays: ``load_arrays`` reads it without unpickling)."""
    np.savez(path, **{k: np.asarray(v) for k, v in arrays.items()})  # type: ignore[arg-type]


def load_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _jsonable(value: Any) -> Any:
    if isinstance(value, collections.abc.Mapping):  # a dict, or the read-only ``history_`` default
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
