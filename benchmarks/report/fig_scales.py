"""The ranges and ticks the figures share: pure functions of the numbers drawn, and the axis settings
that apply them. A few outliers must not stretch a histogram, and a baseline far above the rest must not
squash a σ axis; each figure says what it left off."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from walkbench.simulation.figure_text import literal
from walkbench.simulation.replace import new_file

#: The share of the pooled errors a histogram's x range holds: the central 99 % (0.5 % to 99.5 %).
CENTRAL_SHARE = 0.99

#: An entry whose σ is more than this many times the best entry's is left out of a shared range.
FAR_ABOVE = 3.0

#: Headroom above the highest value kept on a limited axis.
HEADROOM = 1.12


def central_range(errors: Sequence[np.ndarray], share: float = CENTRAL_SHARE) -> tuple[float, float]:
    """A histogram's x range, the same on every panel of one figure: symmetric about zero (so a bias reads
    as an offset from the centre) and wide enough to hold the central ``share`` of the errors pooled over
    the panels. ``errors``: one array of shape (n,) per panel; non-finite values are ignored."""
    pooled = np.concatenate([np.asarray(e, dtype=np.float64).ravel() for e in errors] or [np.zeros(0)])
    pooled = pooled[np.isfinite(pooled)]
    if pooled.size == 0:
        return -1.0, 1.0
    tail = (1.0 - share) / 2.0
    lo, hi = np.quantile(pooled, [tail, 1.0 - tail])
    half = float(max(abs(lo), abs(hi)))
    if half == 0.0:
        half = 1.0  # every error is zero: any range shows that
    return -half, half


def count_outside(errors: np.ndarray, limits: tuple[float, float]) -> int:
    """How many of ``errors`` (shape (n,)) fall outside ``limits`` (lo, hi): drawn on no bin."""
    values = np.asarray(errors, dtype=np.float64)
    return int(np.sum((values < limits[0]) | (values > limits[1])))


def near_the_best(values: Sequence[float], far: float = FAR_ABOVE) -> list[bool]:
    """Which of ``values`` (one per entry: a σ, or an entry's largest σ) are at most ``far`` times the
    smallest: the entries a shared range is fitted to (measured from the best entry, not the median, so
    it holds when the far entries are half of a few). The others (the mean label, a method far
    behind the rest) would squash it; a figure draws them past its edge and says so."""
    finite = np.asarray([v for v in values if np.isfinite(v)], dtype=np.float64)
    if finite.size == 0:
        return [False] * len(values)
    bound = far * float(finite.min())
    if bound <= 0.0:
        return [bool(np.isfinite(v)) for v in values]  # a perfect entry: no scale to measure the others by
    return [bool(np.isfinite(v) and v <= bound) for v in values]


def limited_top(maxima: Sequence[float], far: float = FAR_ABOVE) -> float:
    """The top of a σ axis shared by entries whose largest values are ``maxima``: just above every entry
    near the best (``near_the_best``), so a baseline does not squash the range where the others differ."""
    kept = [m for m, near in zip(maxima, near_the_best(maxima, far)) if near]
    finite = [m for m in maxima if np.isfinite(m)]
    if not finite:
        return 1.0
    return float(HEADROOM * max(kept or finite))


def integer_ticks(ax: Axes) -> None:
    """Ticks at whole numbers only on the x axis (epochs are counted, never halved)."""
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def save(fig: Figure, path: Path, dpi: int = 100) -> Path:
    """Lay the figure out (unless it has its own layout engine) and write it as a PNG, its folder made
    (whole or not at all, and never through a link: ``walkbench.simulation.replace.new_file``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    literal(fig)  # names with a "$" are drawn as written, not parsed as TeX
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    with new_file(path) as temporary:
        fig.savefig(temporary, dpi=dpi, format="png")
    return path
