"""A saved run used online, as a controller would: raw physical samples in, physical estimates out.

``load_streamer(run_folder, mode)`` wraps the run's saved estimator (``walkbench.estimators.stream``) in the
run's own feature selection and z-scoring (``metrics.json`` ``scaling``), so that a caller hands it
what the simulator measures and gets slope (deg) and stiffness kp (N/m) back.

A raw sample is one row of a dataset's feature columns, in physical units, in the order of the
dataset's manifest ``features`` (``walkbench.simulation.sensors.feature_schema``: the order of
``walkbench.simulation.walking.Sample.features``). Which order that is comes from the run's dataset manifest
when it can be read, else from the default simulator config; a caller whose samples come from
elsewhere (another dataset) passes the names in its order as ``raw_features``.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np

from walkbench.estimators.stream import Streamer
from walkbench.simulation.arguments import as_path
from walkbench.simulation.errors import ConfigError, WalkbenchError
from walkbench.simulation.vocabulary import TARGETS

from .sensor_health import SensorHealth
from .timing import Conditions, conditions, one_thread


@dataclass(frozen=True)
class OnlineEstimate:
    """One sample's estimate in physical units: ``mean`` (n_targets,), its predictive ``sigma``
    (n_targets,) or ``None`` (an estimator without one); NaN until the estimator has enough samples.
    ``flags``: the sensor groups that have read constant or out of their training range for longer
    than a window (``sensor_health``): an estimate with any is not to be walked by."""

    mean: np.ndarray
    sigma: np.ndarray | None
    targets: tuple[str, ...]  # the target names, in the order of ``mean``
    units: tuple[str, ...]  # each target's unit (``walkbench.simulation.vocabulary.TARGETS``)
    flags: tuple[str, ...] = ()


class OnlineStreamer:
    """A streamer in physical units: selects and z-scores a raw sample, steps the estimator's
    streamer, scales its estimate back. ``reset()`` starts a walk."""

    def __init__(self, inner: Streamer, raw_features: Sequence[str], scaling: dict, window: int | None = None):
        self.inner = inner
        self.mode = inner.mode
        self.raw_features = tuple(raw_features)
        self.features = tuple(scaling["features"])  # the ones the model reads, in its order
        self.targets = tuple(scaling["targets"])
        self.units = tuple(TARGETS.get(t, "") for t in self.targets)
        position = {name: k for k, name in enumerate(self.raw_features)}
        self._select = np.array([position[name] for name in self.features], dtype=np.int64)
        self._feature_mean = np.asarray(scaling["feature_mean"], np.float64)
        self._feature_std = np.asarray(scaling["feature_std"], np.float64)
        self._target_mean = np.asarray(scaling["target_mean"], np.float64)
        self._target_std = np.asarray(scaling["target_std"], np.float64)
        # The sensors' health over the model's features (None: a caller that gave no window).
        self.health = SensorHealth(self.features, window) if window else None

    def reset(self) -> None:
        self.inner.reset()
        if self.health is not None:
            self.health.reset()

    def normalise(self, raw: np.ndarray) -> np.ndarray:
        """The model's input for a raw sample ``(n_raw,)``: the selected features, z-scored, ``(n_features,)``."""
        x = np.asarray(raw, dtype=np.float64)
        if x.shape != (len(self.raw_features),):
            raise ValueError(
                f"a raw sample is ({len(self.raw_features)},) features in the dataset's order, got shape {x.shape}"
            )
        return ((x[self._select] - self._feature_mean) / self._feature_std).astype(np.float32)

    def update(self, raw: np.ndarray) -> OnlineEstimate:
        """Take one raw sample ``(n_raw,)`` in physical units; return the estimate at it."""
        z = self.normalise(raw)
        estimate = self.inner.update(z)
        mean = np.asarray(estimate.mean, np.float64) * self._target_std + self._target_mean
        sigma = None if estimate.sigma is None else np.asarray(estimate.sigma, np.float64) * self._target_std
        flags = self.health.update(z) if self.health is not None else ()
        return OnlineEstimate(mean, sigma, self.targets, self.units, flags)


def stream_modes(cls) -> tuple[str, ...]:
    """The modes an estimator class streams in: ``exact``, then its ``stream_modes``."""
    return tuple(dict.fromkeys(("exact", *cls.stream_modes)))


def check_mode(cls, mode: str) -> None:
    """``ConfigError`` naming the estimator's modes unless ``mode`` is one of them."""
    modes = stream_modes(cls)
    if mode not in modes:
        raise ConfigError(f"unknown mode {mode!r} for estimator {cls.name}; its modes: {', '.join(modes)}")


def run_raw_features(document: dict) -> list[str]:
    """The raw sample order of a run: its dataset manifest's features, else the default simulator's."""
    from walkbench.simulation.dataset import load_manifest

    folder = document.get("spec", {}).get("dataset")
    if isinstance(folder, str) and folder:
        try:
            manifest = load_manifest(folder)
            return [str(f["name"]) for f in manifest["features"]]
        except (WalkbenchError, OSError, KeyError, TypeError):
            pass  # the dataset moved or was removed: the simulator's default order
    from walkbench.simulation.config import SimConfig

    return simulator_features(SimConfig())


def simulator_features(sim) -> list[str]:
    """The names of ``Sample.features`` for a ``SimConfig`` (``walkbench.simulation.sensors.feature_schema``)."""
    from walkbench.simulation.sensors import feature_schema

    return [f["name"] for f in feature_schema(sim.body.n_sole_vertices, sim.sensors.force_block)]


def load_streamer(
    run_folder: str | os.PathLike,
    mode: str = "exact",
    *,
    raw_features: Sequence[str] | None = None,
    threads: int | None = 1,
) -> OnlineStreamer:
    """A streamer of a run's saved model in physical units (``OnlineStreamer``).

    ``mode``: ``exact`` (any estimator) or one of the estimator's ``stream_modes``. ``raw_features``:
    the names of a raw sample's entries in order (default: the run's dataset order, see the module
    doc). ``threads``: torch threads while it predicts (one: a controller's one sample at a time).
    A folder without a model, a damaged ``metrics.json`` or an unknown mode is a ``ConfigError``.
    """
    from .estimator_params import resolve_estimator
    from .run_folder import load_run_model, read_document

    run_folder = as_path(run_folder, "run_folder")
    if not isinstance(mode, str):
        raise ConfigError(f"mode must be a name (exact or one of the estimator's stream_modes), got {mode!r:.60}")
    document = read_document(run_folder)
    scaling = document["scaling"]
    cls = resolve_estimator(document["estimator"]["name"])
    check_mode(cls, mode)
    names = list(raw_features) if raw_features is not None else run_raw_features(document)
    missing = [str(f) for f in scaling["features"] if f not in names]
    if missing:
        raise ConfigError(
            f"the raw samples lack {len(missing)} feature(s) the model of {run_folder} reads "
            f"({', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''})"
        )
    estimator = load_run_model(cls, run_folder, document)
    if threads is not None:
        if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
            raise ConfigError(f"threads must be a positive whole number, got {threads!r}")
        if "threads" in cls.param_names():
            estimator.set_params(threads=threads)  # set around its own predict calls, restored after
        else:
            torch = sys.modules.get("torch")  # a plugin without the parameter: torch's process-wide count
            if torch is not None:
                torch.set_num_threads(threads)
    return OnlineStreamer(estimator.stream(mode), names, scaling, window=int(document["spec"]["window"]))


@dataclass(frozen=True)
class TargetError:
    """One target's error over a replay: sigma normalised (by the training sigma) and physical."""

    target: str
    unit: str
    std: float  # sigma of estimate - truth, normalised units
    std_phys: float  # the same in the target's unit
    samples: int  # samples with a finite estimate
    #: Normalised sigma in each ``ELAPSED_BLOCK_S`` block of time into the walk (NaN: no finite
    #: estimate there): how a stateful mode drifts as a walk goes on.
    std_by_elapsed: tuple[float, ...] = ()


#: Seconds a block of ``TargetError.std_by_elapsed``.
ELAPSED_BLOCK_S = 10.0


@dataclass(frozen=True)
class StreamResult:
    """What ``bench stream`` measured for one mode."""

    mode: str
    latency_p50_us: float  # median microseconds an update, one thread, after warm-up (NaN: too short)
    latency_p99_us: float
    timed_updates: int  # updates timed (of the longest test walk, after the warm-up)
    warmup: int  # untimed updates before them
    errors: tuple[TargetError, ...]
    conditions: Conditions | None = None  # the machine's state when the updates were timed


def replay_test(
    run_folder: str | os.PathLike, data: str | os.PathLike, mode: str | None = None, *, document: dict | None = None
) -> tuple[dict, list[StreamResult]]:
    """``bench stream``: replay a dataset's test walks sample by sample through ``load_streamer``.

    Checks everything first (the run, the mode, the dataset's checksums and schema, its features
    against the model's), then, for ``mode`` (or ``exact`` and every mode of the estimator), times
    the updates of the longest test walk (``walkbench.estimators.stream.latency_us``) and measures each
    target's error over every test sample where the estimate is finite. Returns the run's
    ``metrics.json`` document (``document``: as ``read_document`` returned it, when the caller read
    it already) and one result a mode.
    """
    from .run_folder import open_run

    run_folder, data = Path(run_folder), Path(data)
    opened = open_run(run_folder, data, document=document)
    if mode is not None:
        check_mode(opened.cls, mode)
    modes = [mode] if mode is not None else list(stream_modes(opened.cls))
    walks = _TestWalks.read(data, opened)
    streamers = [load_streamer(run_folder, m, raw_features=walks.raw_names) for m in modes]
    warmup = max(50, int(opened.spec["window"]))
    target_std = np.asarray(opened.scaling["target_std"], np.float64)
    return opened.document, [_replay(streamer, walks, warmup, target_std) for streamer in streamers]


@dataclass(frozen=True)
class _TestWalks:
    """A dataset's test walks as ``bench stream`` replays them: raw samples, the run's labels, where
    each walk starts, and the block of ``ELAPSED_BLOCK_S`` seconds each sample falls in."""

    raw_names: list[str]
    raw: np.ndarray
    truth: np.ndarray
    starts: np.ndarray  # the first sample of each walk, then the end
    block: np.ndarray
    n_blocks: int

    @classmethod
    def read(cls, data: Path, opened) -> _TestWalks:
        """The test split of ``data``, checked: its columns against the manifest, the run's labels present."""
        from walkbench.simulation.dataset import load_split
        from walkbench.simulation.integrity import check_columns
        from walkbench.simulation.vocabulary import label_columns

        frame = load_split(data, "test")
        check_columns(data, opened.manifest, list(frame.columns), "test")
        label_source = str(opened.spec.get("label", "hip"))  # read_document checked it
        columns = label_columns(label_source)
        truth_columns = [columns.get(t, t) for t in opened.scaling["targets"]]
        absent = [c for c in truth_columns if c not in frame.columns]
        if absent or frame.empty:
            raise ConfigError(
                f"{data}/test.parquet has no {'samples' if frame.empty else 'column ' + ', '.join(absent)}"
                f" (the run's labels are {label_source}'s)"
            )
        raw_names = [str(f["name"]) for f in opened.manifest["features"]]
        t = frame["t"].to_numpy(np.float64)
        # Blocks [0, B), [B, 2B), ...; the walk's last sample (t = its length) joins the last block.
        n_blocks = max(1, int(np.ceil(t.max() / ELAPSED_BLOCK_S))) if len(t) else 1
        walk_ids = frame["episode"].to_numpy()
        return cls(
            raw_names=raw_names,
            raw=frame[raw_names].to_numpy(np.float64),
            truth=frame[truth_columns].to_numpy(np.float64),
            starts=np.concatenate([[0], np.flatnonzero(np.diff(walk_ids)) + 1, [len(frame)]]),
            block=np.minimum(t // ELAPSED_BLOCK_S, n_blocks - 1).astype(np.int64),
            n_blocks=n_blocks,
        )


def _replay(streamer, walks: _TestWalks, warmup: int, target_std: np.ndarray) -> StreamResult:
    """One mode: its estimate at every test sample (each walk from ``reset``), the update latency on
    the longest walk, and each target's error."""
    from walkbench.estimators.stream import latency_us

    from . import metrics

    estimates = np.full(walks.truth.shape, np.nan)
    for begin, end in zip(walks.starts[:-1], walks.starts[1:]):
        streamer.reset()
        for k in range(begin, end):
            estimates[k] = streamer.update(walks.raw[k]).mean
    longest = int(np.argmax(np.diff(walks.starts)))
    walk = walks.raw[walks.starts[longest] : walks.starts[longest + 1]]
    # latency_us only resets the streamer and times its updates: the physical one is timed whole.
    state = conditions()
    with one_thread():  # torch's threads and every BLAS pool held to one
        times = latency_us(cast(Streamer, streamer), walk, warmup=warmup) if len(walk) > warmup else np.array([np.nan])
    errors = []
    for j, target in enumerate(streamer.targets):
        finite = np.isfinite(estimates[:, j])
        error = estimates[:, j] - walks.truth[:, j]
        summary = metrics.error_summary(error[finite])
        by_elapsed = tuple(
            metrics.error_summary(error[finite & (walks.block == b)])["std"] / target_std[j]
            for b in range(walks.n_blocks)
        )
        errors.append(
            TargetError(
                target, streamer.units[j], summary["std"] / target_std[j], summary["std"], int(finite.sum()), by_elapsed
            )
        )
    return StreamResult(
        streamer.mode,
        float(np.percentile(times, 50)),
        float(np.percentile(times, 99)),
        int(np.isfinite(times).sum()),
        warmup,
        tuple(errors),
        state,
    )
