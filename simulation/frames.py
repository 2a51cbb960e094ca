"""One pose a sample, for the figures and animations of a walk (``bench data show``, ``bench walk``).

``FrameRecorder`` is the ``record`` callback of ``walking.simulate``: at every sample it keeps the
time, the body's points (``biped.skeleton``), each sole vertex's contact force and the controller's
state, and counts the seconds it spent (so a caller timing the loop can leave them out).
"""

from __future__ import annotations

import time
from typing import Any


class FrameRecorder:
    """``simulate(..., record=FrameRecorder(body))``; the frames are in ``frames`` afterwards."""

    def __init__(self, body: Any):
        self.body = body
        self.frames: list[dict] = []
        self.seconds = 0.0

    def __call__(self, t: float, biped: Any, contact: Any, controller: Any) -> None:
        from .biped import skeleton

        start = time.perf_counter()
        q, _ = biped.joint_states()
        self.frames.append(
            {
                "t": t,
                "points": skeleton(q, self.body),
                "forces": contact.vertex_force.copy(),
                "state": controller.fsm_state(),
            }
        )
        self.seconds += time.perf_counter() - start
