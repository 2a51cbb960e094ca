"""Estimators online: one estimate at every 30 Hz sample, from the stream of samples as it arrives.

``estimator.stream(mode)`` returns a ``Streamer``: ``reset()`` forgets the walk so far (call it when
a walk starts); ``update(sample)`` takes one sample, ``(n_features,)`` of the selected, z-scored
features the estimator was fitted on, and returns an ``Estimate``: ``mean`` ``(n_targets,)`` in
normalised units and ``std`` ``(n_targets,)``, the predictive sigma, where the estimator has one
(``None`` where it has none).

Modes:

- ``exact`` (every estimator, plugins included, with nothing to write): a ring buffer of the last
  ``window`` samples, handed to ``predict`` as one window in memory aligned to ``ALIGNMENT`` bytes.
  Its estimate is ``predict``'s on the same window at that alignment, bit for bit. (A matrix
  product's last bits can depend on where its operand starts in memory, as with the GEMM kernels
  torch uses on AVX2: the built-in estimators copy their input into memory of their own, so their
  ``predict`` is the same at any address; a plugin's may differ in the last bits at another.)
  Until ``window`` samples have arrived since ``reset`` it returns NaN: there is no window yet.
- ``stateful`` (an estimator that has a recursive form of its own): one step a sample, carrying its
  state from sample to sample and never resetting it inside a walk. The recurrent nets carry their
  hidden state (one LSTM step a sample instead of ``window``); the EKF steps its filters. It answers
  from the first sample on.

An estimator lists the modes it is meant to run online in as ``stream_modes`` (``bench run``
measures each); ``exact`` is there for every estimator even where it is not listed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from .calling import predict_with_sigma
from .shape import InputShape

if TYPE_CHECKING:
    from .base import BaseEstimator
    from .novelty import NoveltyModel, RunningSummary
    from .uncertainty import SigmaModel

#: Every mode name a streamer may have.
MODES = ("exact", "stateful")


class Estimate(NamedTuple):
    """One sample's estimate: ``mean`` (n_targets,) and its predictive ``sigma`` (n_targets,) or
    ``None``, normalised. (``std`` is the error spread in walkbench's vocabulary, never this σ.)"""

    mean: np.ndarray
    sigma: np.ndarray | None

    @property
    def std(self) -> np.ndarray | None:
        """The predictive σ under its name before walkbench 0.2 (``sigma``); removed in 0.3."""
        import warnings

        warnings.warn("Estimate.std is now Estimate.sigma (removed in walkbench 0.3)", DeprecationWarning, stacklevel=2)
        return self.sigma


class Streamer(Protocol):
    """What ``stream`` returns."""

    #: The mode (``exact`` or ``stateful``).
    mode: str

    def reset(self) -> None:
        """Forget every sample so far (a new walk starts)."""

    def update(self, sample: np.ndarray) -> Estimate:
        """Take one z-scored sample ``(n_features,)``; return the estimate at it."""
        ...


#: The byte alignment of the window ``exact`` streaming hands to ``predict`` (a cache line, and
#: what torch's CPU allocator gives).
ALIGNMENT = 64


def aligned_empty(shape: tuple[int, ...], dtype: type = np.float32) -> np.ndarray:
    """An uninitialised C-contiguous array whose first element sits at an ``ALIGNMENT``-byte address."""
    itemsize = np.dtype(dtype).itemsize
    raw = np.empty(int(np.prod(shape)) * itemsize + ALIGNMENT, dtype=np.uint8)
    offset = -raw.ctypes.data % ALIGNMENT
    return raw[offset : offset + int(np.prod(shape)) * itemsize].view(dtype).reshape(shape)


def aligned_copy(X: np.ndarray) -> np.ndarray:
    """``X`` as float32, copied into ``aligned_empty`` memory."""
    out = aligned_empty(np.shape(X))
    np.copyto(out, X, casting="unsafe")
    return out


def check_sample(sample: np.ndarray, n_features: int) -> np.ndarray:
    """``sample`` as a float32 vector of ``n_features`` (``ValueError`` for another shape)."""
    x = np.asarray(sample, dtype=np.float32)
    if x.shape != (n_features,):
        raise ValueError(f"a sample is ({n_features},) features, got shape {x.shape}")
    return x


class WindowStreamer:
    """The ``exact`` mode: ``predict`` on a ring buffer of the last ``window`` samples.

    The buffer holds every sample twice, at ``i`` and ``i + window``, so the last ``window``
    samples are always one contiguous slice, copied into one aligned window (``ALIGNMENT``) that
    ``predict`` reads: the same address for every update.
    """

    mode = "exact"

    def __init__(self, estimator: BaseEstimator, shape: InputShape):
        self.estimator = estimator
        self.shape = shape
        self._buffer = np.zeros((2 * shape.window, shape.n_features), dtype=np.float32)
        self._window = aligned_empty((1, shape.window, shape.n_features))
        self._nan = np.full(shape.n_targets, np.nan)
        self._with_std: bool | None = None  # learnt at the first full window
        self._count = 0

    def reset(self) -> None:
        self._count = 0

    def update(self, sample: np.ndarray) -> Estimate:
        x = check_sample(sample, self.shape.n_features)
        window = self.shape.window
        slot = self._count % window
        self._buffer[slot] = x
        self._buffer[slot + window] = x
        self._count += 1
        if self._count < window:
            return Estimate(self._nan.copy(), None if self._with_std is False else self._nan.copy())
        start = self._count % window
        np.copyto(self._window[0], self._buffer[start : start + window])
        return self._predict(self._window)

    def _predict(self, X: np.ndarray) -> Estimate:
        if self._with_std is not False:  # asked until the estimator shows it has no sigma
            mean, std = predict_with_sigma(self.estimator, X)
            self._with_std = std is not None
            return Estimate(mean[0], None if std is None else std[0])
        return Estimate(np.asarray(self.estimator.predict(X), np.float64)[0], None)


class SigmaStreamer:
    """A mode's streamer with the estimator's calibrated sigma (``walkbench.estimators.uncertainty``) put on
    its estimates: the streamer's own sigma, where it has one, is the calibration's base, as in
    ``predict``. With a ``novelty`` model (``walkbench.estimators.novelty``) it keeps the running
    summary of the last ``window`` samples and widens the sigma by their novelty once it holds a full
    window, as ``predict`` widens a window's."""

    def __init__(self, inner: Streamer, sigma: SigmaModel, novelty: NoveltyModel | None = None, *, window: int = 0):
        self.inner = inner
        self.sigma = sigma
        self.novelty = novelty
        self.mode = inner.mode
        self._recent: RunningSummary | None = None
        if novelty is not None:
            from .novelty import RunningSummary

            if not (isinstance(window, int) and window >= 1):
                raise ValueError(f"a sigma widened by novelty needs the window it was fitted on, got window={window!r}")
            self._recent = RunningSummary(window, len(novelty.group_of))

    def __getattr__(self, name: str) -> object:
        # What the wrapper does not define is the wrapped streamer's (its state, for inspection).
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self) -> None:
        self.inner.reset()
        if self._recent is not None:
            self._recent.reset()

    def update(self, sample: np.ndarray) -> Estimate:
        mean, base = self.inner.update(sample)
        if self._recent is not None:
            self._recent.push(sample)  # the inner streamer checked it
        if not np.isfinite(mean).all():
            return Estimate(mean, np.where(np.isfinite(mean), self.sigma.one(mean, base), np.nan))
        sigma = self.sigma.one(mean, base)
        if self.novelty is not None and self._recent is not None and self._recent.full:
            sigma = self.novelty.widen_one(sigma, self._recent.summary())
        return Estimate(mean, sigma)


def latency_us(streamer: Streamer, samples: np.ndarray, *, warmup: int = 50) -> np.ndarray:
    """Microseconds each ``update`` took, ``(len(samples) - warmup,)``, after ``warmup`` untimed ones.

    ``samples`` ``(n, n_features)``: consecutive z-scored samples of one walk, fed in order after a
    ``reset`` (so an ``exact`` streamer's buffer is full once ``warmup`` reaches its window). The
    caller sets the threads (a latency is quoted for one thread).
    """
    samples = np.asarray(samples, dtype=np.float32)
    streamer.reset()
    return call_us(streamer.update, samples, warmup=warmup)


def call_us(call: Callable[[Any], Any], inputs: Sequence[Any] | np.ndarray, *, warmup: int) -> np.ndarray:
    """Microseconds each ``call(x)`` took for ``inputs[warmup:]``, after ``inputs[:warmup]`` untimed
    (each call timed alone with ``perf_counter_ns``). The caller holds the threads."""
    import time

    if len(inputs) <= warmup:
        raise ValueError(f"{len(inputs)} inputs leave none to time after a warm-up of {warmup}")
    for x in inputs[:warmup]:
        call(x)
    clock = time.perf_counter_ns
    times = np.empty(len(inputs) - warmup)
    for k, x in enumerate(inputs[warmup:]):
        start = clock()
        call(x)
        times[k] = clock() - start
    return times / 1e3
