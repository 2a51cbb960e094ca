"""A dataset walked by a run's model: the estimated gait as a ``walkbench.simulation.belief.Gait``.

Each walk of such a dataset is the walk ``bench walk RUN --controller estimated`` makes: the run's
streamer hears every sample (``walk.EstimateRecorder``) and its estimate is the terrain-aware
controller's belief for the steps that follow (``beliefs.EstimatedBelief``), while the dataset
keeps the truth as its labels. It is the sensor stream the loop produces under that estimator,
which a DAgger round aggregates into the estimator's training data.

``ModelGait.of_run`` checks the run before any walk: a model that loads, a mode it streams in
(default: ``stateful`` where it has one, one step a sample), features the simulator produces, a
``delay`` the loop allows (the belief that many seconds late, as the suite's ``[loop]`` walks it).
Its ``identity`` (the estimator, the mode, the delay, ``model_digest``, a sha256 of the model's
files and of the scaling it reads samples with, and the version of the code that walks the loop)
is what the dataset's manifest records and its cache key includes; each walk checks the digest
again when it loads the model, so a run folder changed while its walks are made stops them.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from walkbench.simulation.arguments import as_path
from walkbench.simulation.belief import BeliefSource
from walkbench.simulation.config import SimConfig
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.integrity import file_sha256

from .beliefs import check_controller, controller_belief
from .estimator_params import resolve_estimator
from .loop_runner import loop_code
from .online_model import check_mode, load_streamer, simulator_features, stream_modes
from .run_folder import read_document
from .walk import LABEL_FIELDS, EstimateRecorder


def model_digest(run_folder: Path) -> str:
    """sha256 over the files of a run's ``model/`` (by name) and the spec and scaling of its
    ``metrics.json``: everything a streamer of the run computes with."""
    document = read_document(run_folder)
    digest = hashlib.sha256(json.dumps([document["spec"], document["scaling"]], sort_keys=True).encode())
    model = run_folder / "model"
    for path in sorted(p for p in model.rglob("*") if p.is_file()):
        digest.update(path.relative_to(model).as_posix().encode())
        digest.update(file_sha256(path).encode())
    return digest.hexdigest()


@dataclass(frozen=True)
class ModelGait:
    """The estimated gait of the model in ``run_folder``, streaming in ``mode``; ``estimator`` and
    ``model`` (its ``model_digest``) say which model it is."""

    run_folder: str
    mode: str
    estimator: str
    model: str  # model_digest
    code: str  # loop_runner.loop_code(): the simulation and the harness files that walk the loop
    delay: float = 0.0  # s the belief is late

    @classmethod
    def of_run(
        cls, run_folder: str | os.PathLike, sim: SimConfig, mode: str | None = None, delay: float = 0.0
    ) -> ModelGait:
        """The gait of a run's model on walks of ``sim``, checked (``ConfigError`` in one line)."""
        check_controller("estimated", delay, has_run=True)
        folder = as_path(run_folder, "run")
        document = read_document(folder)
        estimator = resolve_estimator(document["estimator"]["name"])
        if mode is None:
            mode = "stateful" if "stateful" in stream_modes(estimator) else "exact"
        check_mode(estimator, mode)
        load_streamer(folder, mode, raw_features=simulator_features(sim))  # a model that loads, on these samples
        return cls(str(folder.resolve()), mode, estimator.name, model_digest(folder), loop_code(), float(delay))

    def identity(self) -> dict[str, Any]:
        return {
            "controller": "estimated",
            "estimator": self.estimator,
            "mode": self.mode,
            "delay_s": self.delay,
            "model": self.model,
            "code": self.code,
        }

    def open(self, sim: SimConfig) -> tuple[EstimateRecorder, BeliefSource]:
        folder = Path(self.run_folder)
        if model_digest(folder) != self.model:
            raise ConfigError(f"{folder}: its model changed since its walks began; make the dataset again")
        streamer = load_streamer(folder, self.mode, raw_features=simulator_features(sim))
        streamer.reset()
        recorder = EstimateRecorder(streamer, LABEL_FIELDS["hip"], streamer.targets)
        belief = controller_belief("estimated", estimates=recorder, delay_s=self.delay, rate_hz=sim.sensors.rate_hz)
        assert belief is not None  # an estimated controller always has a source
        return recorder, belief
