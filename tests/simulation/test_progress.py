"""Progress off a terminal: plain lines every 10 % or 30 s, whichever comes first."""

import io

from walkbench.simulation.progress import PlainProgress, progress_bar


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_plain_lines_every_tenth_of_the_total():
    stream, clock = io.StringIO(), Clock()
    with PlainProgress(380, "walks", "walk", stream=stream, clock=clock) as bar:
        for _ in range(380):
            clock.now += 0.5
            bar.update()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 10
    assert lines[0] == "walks 38/380 (10 %), 19 s" and lines[-1] == "walks 380/380 (100 %), 190 s"


def test_plain_lines_every_30_seconds_when_the_tenths_are_slow():
    stream, clock = io.StringIO(), Clock()
    bar = PlainProgress(1000, "cells", stream=stream, clock=clock)
    clock.now = 31.0
    bar.update()
    bar.set_postfix(val="0.1234")
    clock.now = 40.0
    bar.update()  # neither 10 % nor 30 s since the last line
    bar.close()  # the last count is always printed
    assert stream.getvalue().splitlines() == ["cells 1/1000 (0 %), 31 s", "cells 2/1000 (0 %), 40 s, val=0.1234"]


def test_a_stream_that_is_not_a_terminal_gets_plain_lines_and_disabled_stays_silent():
    stream = io.StringIO()
    assert isinstance(progress_bar(3, "walks", "walk", stream=stream), PlainProgress)
    quiet = progress_bar(3, "walks", "walk", enabled=False, stream=stream)
    quiet.update()
    quiet.close()
    assert stream.getvalue() == ""
