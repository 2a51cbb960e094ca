"""Progress on stderr: a tqdm bar on a terminal, plain lines where a bar would be lost.

A log file, ``tee`` or CI gets no usable tqdm bar (carriage returns, or nothing when tqdm is
disabled), so there ``progress_bar`` prints a line every 10 % or every 30 s, whichever comes
first: ``walks 38/380 (10 %), 52 s``. One helper for the whole pipeline: the dataset and the suites
use it directly; estimators never import it (they import nothing of ``simulation``) and get it
from the harness as their ``fit(..., progress=progress_bar)`` argument.
"""

from __future__ import annotations

import sys
import time

#: A plain line at least this often, as a fraction of the total and in seconds.
EVERY_FRACTION = 0.10
EVERY_SECONDS = 30.0


class PlainProgress:
    """A counter that prints ``desc done/total (p %), s`` lines; the tqdm calls used here, nothing more.
    ``unit`` appears only when the total is unknown."""

    def __init__(self, total: int | None, desc: str, unit: str = "", *, stream=None, clock=time.monotonic):
        self.total, self.desc, self.unit = total, desc, unit
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock
        self.count = 0
        self.postfix = ""
        self._start = self._last_time = clock()
        self._last_count = 0

    def __enter__(self) -> PlainProgress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def set_postfix(self, **values) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def update(self, n: int = 1) -> None:
        self.count += n
        now = self.clock()
        step = max(1.0, EVERY_FRACTION * self.total) if self.total else None
        if (step is not None and self.count - self._last_count >= step) or now - self._last_time >= EVERY_SECONDS:
            self._print(now)

    def close(self) -> None:
        if self.count != self._last_count:
            self._print(self.clock())

    def _print(self, now: float) -> None:
        done = (
            f"{self.count}/{self.total} ({100 * self.count / self.total:.0f} %)"
            if self.total
            else f"{self.count} {self.unit}".rstrip()
        )
        extra = f", {self.postfix}" if self.postfix else ""
        print(f"{self.desc} {done}, {now - self._start:.0f} s{extra}", file=self.stream, flush=True)
        self._last_time, self._last_count = now, self.count


def progress_bar(total: int | None, desc: str, unit: str = "", *, enabled: bool = True, stream=None):
    """A bar with ``update(n)``, ``set_postfix(**values)``, ``close()`` (and ``with``): tqdm on a
    terminal, ``PlainProgress`` lines elsewhere, silent when not ``enabled``."""
    stream = stream if stream is not None else sys.stderr
    if enabled and not _is_terminal(stream):
        return PlainProgress(total, desc, unit, stream=stream)
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit or "it", disable=not enabled, leave=False, file=stream)


def _is_terminal(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def say(message: str) -> None:
    """A line of news for the user (waiting, resuming, reusing), on stderr beside the progress."""
    print(message, file=sys.stderr, flush=True)
