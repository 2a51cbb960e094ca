"""The terrain-aware controller's belief, by the name ``--controller`` gives it.

- ``blind``: no belief (the thesis's walker; ``simulate`` gets no source).
- ``oracle``: the simulator's truth of the segment under the hip (``walkbench.simulation.belief.Oracle``).
  The hip's segment, the thesis's label, walked as well as the stance foot's when the law was
  chosen and needs no notion of which foot stands.
- ``estimated``: a run's streamer. Its estimate of a sample is made by the walk's estimate
  recorder, which hears the sample before the belief is asked, so the belief is the estimate of
  that same sample, in physical units (NaN until the streamer answers: the belief stays blind).

Any of them can be ``delay_s`` late (``walkbench.simulation.belief.Delayed``, whole samples).
"""

from __future__ import annotations

from typing import Any

from walkbench.simulation.belief import Answer, BeliefSource, Delayed, Oracle
from walkbench.simulation.config import AdaptationConfig
from walkbench.simulation.dataset import is_number
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.vocabulary import CONTROLLERS

#: The longest simulated lag ``delay`` may add (s): beyond it the belief is of ground walked long ago.
MAX_DELAY_S = 10.0


def check_controller(controller: object, delay_s: object, *, has_run: bool) -> None:
    """``ConfigError`` for a controller name, a delay or a missing run that no walk can be made with."""
    if controller not in CONTROLLERS:
        raise ConfigError(f"unknown controller {controller!r:.40}; known: {', '.join(CONTROLLERS)}")
    if controller == "estimated" and not has_run:
        raise ConfigError("--controller estimated needs a run folder (its estimator is the belief): bench walk RUN")
    if not is_number(delay_s) or not 0.0 <= float(delay_s) <= MAX_DELAY_S:  # type: ignore[arg-type]
        raise ConfigError(f"delay must be in [0, {MAX_DELAY_S:g}] s, got {delay_s!r:.40}")


#: The belief an estimate from a stream with flagged sensors gives way to: flat ground as stiff as the
#: law's range allows, under which every offset of the law is zero, the blind walker's gait.
BLIND_BELIEF = (0.0, AdaptationConfig().kp_range[1])


class EstimatedBelief:
    """The belief from a run's estimate of the current sample (see the module's docstring):
    ``estimates`` has an ``answer()`` giving (slope deg, kp N/m) of its last estimate."""

    def __init__(self, estimates: Any):
        self.estimates = estimates

    def reset(self) -> None:
        pass  # the streamer is the recorder's, reset with the walk

    def update(self, sample: Any) -> Answer:
        return self.estimates.answer()


def controller_belief(
    controller: str, *, estimates: Any = None, delay_s: float = 0.0, rate_hz: float = 30.0
) -> BeliefSource | None:
    """The source ``simulate`` walks by for ``controller`` (None: blind), ``delay_s`` late."""
    source: BeliefSource
    if controller == "blind":
        return None
    if controller == "oracle":
        source = Oracle("hip")
    elif controller == "estimated" and estimates is not None:
        source = EstimatedBelief(estimates)
    else:
        raise ConfigError(f"controller {controller!r} cannot walk here (estimated needs a run's estimates)")
    return Delayed.by_seconds(source, delay_s, rate_hz) if delay_s > 0 else source
