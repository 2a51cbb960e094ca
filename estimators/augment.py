"""Training-time augmentation of the networks' batches: sensors that die, read noisy, or drift.

A robot's sensors fail in ways no training walk shows. Each option changes the training batches
only (never validation or test windows: the harness scores what the sensors really read), drawn
from a generator of its own seeded by the fit's seed, so that a fit with every option off draws
exactly the batches it drew before (the default: off, the thesis's protocol).

- ``aug_dropout``: the probability that a sensor group reads dead in a window, each group drawn
  on its own. A dead sensor reads zero in its physical unit (the z-scored value of 0 N, 0 m, 0 rad),
  for the whole window. The groups (``sensor_groups``): each body's state (distance, angle, angular
  velocity; the torso's with its velocities), the left foot's forces, and the heel and toe halves of
  the right foot's forces; and, drawn on its own with the same probability, every force sensor of
  both feet at once (the board that reads them: the state alone is left). The right foot's forces
  are never dead alone: that is the robustness suite's ``dead_force_sensor`` shift, kept out of
  training so that the test stays a test; in a window where both its halves were drawn, one of them
  (at random) reads as it should, and they die together only where the left foot's do too.
- ``aug_noise``: Gaussian noise added to every feature at every step, as a fraction of the feature's
  training σ (the features are z-scored, so in z units as given).
- ``aug_drift``: a gain and a bias a feature and window, gain 1 + N(0, drift) on the physical reading
  and bias N(0, drift) training σ: a calibration that has drifted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import in_range, one_of
from .windows import WindowSet

#: Where each augmentation option's value must lie, for ``param_checks``.
CHECKS = {
    "aug_dropout": (in_range(0.0, 1.0), "a probability in [0, 1]"),
    "aug_noise": (in_range(0.0, 2.0), "a fraction of each feature's σ in [0, 2]"),
    "aug_drift": (in_range(0.0, 1.0), "in [0, 1] (the gain's and bias's σ)"),
    "aug_groups": (one_of("all", "forces", "state"), "all, forces or state (the sensors that may die)"),
}
#: The options whose nonzero value turns augmentation on (``aug_groups`` only says which sensors die).
RATES = ("aug_dropout", "aug_noise", "aug_drift")
#: The force group the robustness suite kills, never dead alone in training.
HELD_OUT_FOOT = "r"
#: The first force feature of a foot's toe half (features 0-5 heel, 6-10 toe of the 11).
TOE_START = 6


@dataclass(frozen=True)
class Augmentation:
    """The options of one fit (all zero: none)."""

    dropout: float = 0.0
    noise: float = 0.0
    drift: float = 0.0
    groups: str = "all"

    @property
    def active(self) -> bool:
        return bool(self.dropout or self.noise or self.drift)


def sensor_group(name: str) -> str:
    """The sensor a feature comes from, by its name: a foot's forces (``r_foot forces``), or a body's
    state (``torso`` with its velocities, ``l_upper_leg``, ``r_foot``, ...)."""
    if "_foot_force" in name:
        return f"{name.split('_foot_force')[0]}_foot forces"
    return "torso" if name.startswith("torso") else name.rsplit("_", 1)[0]


def sensor_groups(schema: list[dict], kind: str = "all") -> tuple[list[np.ndarray], tuple[int, int] | None]:
    """The feature columns of each sensor group that may read dead (``sensor_group``'s, the held-out
    foot's forces split into heel and toe halves; of the features of schema group ``kind`` only,
    unless ``all``), and the indices (into that list) of those two halves (None where it lacks one)."""
    held_out = f"{HELD_OUT_FOOT}_foot forces"
    groups: dict[str, list[int]] = {}
    for i, feature in enumerate(schema):
        if kind != "all" and feature["group"] != kind:
            continue
        name = str(feature["name"])
        key = sensor_group(name)
        if key == held_out:
            key += " toe" if int(name.split("_foot_force")[1]) >= TOE_START else " heel"
        groups.setdefault(key, []).append(i)
    names = list(groups)
    halves = [f"{held_out} {h}" for h in ("heel", "toe")]
    held = (names.index(halves[0]), names.index(halves[1])) if all(h in groups for h in halves) else None
    return [np.asarray(v, dtype=np.int64) for v in groups.values()], held


def fault_values(train: WindowSet) -> tuple[np.ndarray, np.ndarray]:
    """In ``train``'s z units, per feature: what a dead sensor reads (zero in its physical unit), and
    the offset a gain on the physical reading adds per unit of gain (``gain * x + (gain - 1) * offset``)."""
    mean = np.asarray(train.feature_mean, dtype=np.float64)
    std = np.asarray(train.feature_std, dtype=np.float64)
    return ((0.0 - mean) / std).astype(np.float32), (mean / std).astype(np.float32)


def drifted(x: np.ndarray, gain: np.ndarray, bias: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """z-scored readings ``x`` of a sensor whose gain on the physical reading is ``gain`` and whose
    bias is ``bias`` (in training σ), ``offset`` from ``fault_values``."""
    return gain * x + (gain - 1.0) * offset + bias


class Augmenter:
    """Applies an ``Augmentation`` to training batches of one window set (see the module)."""

    def __init__(self, options: Augmentation, train: WindowSet, seed: int):
        self.options = options
        # A stream of its own: the batches' draws are the same with augmentation on or off.
        self.rng = np.random.default_rng([seed, 0xA5])
        self.groups, self.held = sensor_groups(train.schema, options.groups)
        board = options.groups in ("all", "forces")  # every force sensor at once: the board dies
        forces = [i for i, f in enumerate(train.schema) if board and f["group"] == "forces"]
        self.forces = np.asarray(forces, dtype=np.int64)
        self.dead, self.offset = fault_values(train)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """A changed copy of the batch ``x`` ``(batch, window, features)`` (``x`` itself when off)."""
        o = self.options
        if not o.active:
            return x
        x = np.array(x, dtype=np.float32, copy=True)
        n, _, f = x.shape
        if o.drift:
            gain = 1.0 + self.rng.normal(0.0, o.drift, size=(n, 1, f)).astype(np.float32)
            bias = self.rng.normal(0.0, o.drift, size=(n, 1, f)).astype(np.float32)
            x = drifted(x, gain, bias, self.offset)
        if o.noise:
            x += self.rng.normal(0.0, o.noise, size=x.shape).astype(np.float32)
        if o.dropout:
            dead = self.rng.random((n, len(self.groups))) < o.dropout
            if self.held is not None:
                both = dead[:, self.held[0]] & dead[:, self.held[1]]
                keep = np.where(self.rng.random(n) < 0.5, self.held[0], self.held[1])
                dead[np.flatnonzero(both), keep[both]] = False
            boards = self.rng.random(n) < o.dropout if len(self.forces) else np.zeros(n, dtype=bool)
            for rows, columns in [*((dead[:, k], c) for k, c in enumerate(self.groups)), (boards, self.forces)]:
                rows = np.flatnonzero(rows)
                if len(rows):
                    x[np.ix_(rows, np.arange(x.shape[1]), columns)] = self.dead[columns]
        return x
