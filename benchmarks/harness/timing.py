"""The one way walkbench times a call, and the conditions it records beside every figure.

Every latency the harness reports (``bench run``'s predict µs a window, the online update
latencies in ``metrics.json``, ``bench stream``'s) is timed the same way:

- single calls, each timed with ``perf_counter_ns``, after untimed warm-up calls
  (``walkbench.estimators.stream.call_us``; ``latency_us`` for a streamer's updates);
- on one thread: the estimator's own ``threads`` parameter, else torch's process-wide count, and
  every BLAS/OpenMP pool held to one (``one_thread``); a latency is a property of one core;
- summarised as the median and the 99th percentile;
- with the machine's state beside it (``Conditions``: the threads used, the last minute's load
  average and the cores this process may use), because under load the same call took many times
  longer (a 2-core machine at load 6 gave 24 ms where it gave 2 ms idle). A figure is comparable
  with another only where both were timed at a load well below the cores.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from walkbench.simulation.vocabulary import cpu_count


@dataclass(frozen=True)
class Conditions:
    """Under what a figure was timed: ``threads`` (1), the 1-minute ``load`` average when timing
    began (None where the system does not say), and the ``cores`` this process may use."""

    threads: int
    load: float | None
    cores: int

    def to_document(self) -> dict[str, Any]:
        return {"threads": self.threads, "load_1min": self.load, "cores": self.cores}

    @classmethod
    def from_document(cls, document: Any) -> Conditions | None:
        """The conditions of a ``metrics.json`` (None for one timed before they were recorded)."""
        if not isinstance(document, dict):
            return None
        load = document.get("load_1min")
        return cls(
            threads=int(document.get("threads") or 1),
            load=float(load) if isinstance(load, (int, float)) else None,
            cores=int(document.get("cores") or 1),
        )

    def text(self) -> str:
        """One phrase for a log line: ``one thread, load 0.42 on 2 cores``."""
        threads = "one thread" if self.threads == 1 else f"{self.threads} threads"
        load = f"load {self.load:.2f}" if self.load is not None else "load unknown"
        return f"{threads}, {load} on {self.cores} core(s)"


def conditions() -> Conditions:
    """The machine's state now, for a figure timed on one thread (``one_thread``)."""
    try:
        load: float | None = round(os.getloadavg()[0], 2)
    except (OSError, AttributeError):
        load = None
    return Conditions(threads=1, load=load, cores=cpu_count())


@contextlib.contextmanager
def one_thread(estimator: Any = None) -> Iterator[None]:
    """The block on one thread: ``estimator``'s ``threads`` parameter where it has one, else torch's
    process-wide count where torch is loaded; BLAS pools held to one thread as well."""
    from threadpoolctl import threadpool_limits

    own = estimator is not None and "threads" in estimator.param_names()
    torch = None if own else sys.modules.get("torch")
    saved = estimator.threads if own else (torch.get_num_threads() if torch is not None else None)
    if own:
        estimator.set_params(threads=1)
    elif torch is not None:
        torch.set_num_threads(1)
    try:
        with threadpool_limits(1):
            yield
    finally:
        if own:
            estimator.set_params(threads=saved)
        elif torch is not None:
            torch.set_num_threads(saved)
