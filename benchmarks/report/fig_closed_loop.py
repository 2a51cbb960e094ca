"""The closed loop's figures: the fall rate on each ground (with its 95 % Wilson interval) and the
mean speed, one line for blind, one for the oracle and one for each training's best estimator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from . import fig_scales
from .closed_loop import Loop, Ranked, walker_name

COLOURS = {"blind": "black", "oracle": "tab:green"}
#: The estimators' lines, in rank order (no green: the oracle's).
ESTIMATOR_COLOURS = ("tab:blue", "tab:red", "tab:purple", "tab:orange", "tab:brown", "tab:cyan")


def _colour(walkers: list, k: int) -> str:
    walker = walkers[k]
    if walker[0] in COLOURS:
        return COLOURS[walker[0]]
    rank = sum(1 for w in walkers[:k] if w[0] not in COLOURS)
    return ESTIMATOR_COLOURS[rank % len(ESTIMATOR_COLOURS)]


def ground_label(loop: Loop, ground: str) -> str:
    """``±15°``, or ``±12°, soft`` for a ground of stiffness at most 1,000 N/m."""
    return f"±{loop.slopes[ground]:g}°" + (", soft" if loop.soft[ground] else "")


def shown_walkers(loop: Loop, ranked: list[Ranked]) -> list[tuple[str, str, str]]:
    """Blind, the oracle, and the best-ranked estimator of each training."""
    best: dict[str, tuple[str, str, str]] = {}
    for r in ranked:  # fewest falls first
        best.setdefault(r.walker[2], r.walker)
    return [w for w in loop.walkers if w[0] != "estimated"] + list(best.values())


def _series(loop: Loop, walker, value) -> np.ndarray:
    return np.array([value(s) if (s := loop.stats.get((walker, g))) else np.nan for g in loop.grounds])


def falls_figure(path: Path, loop: Loop, ranked: list[Ranked]) -> Path:
    """Fall rate against the ground, a line per shown walker, the Wilson interval as error bars."""
    fig = Figure(figsize=(6.4, 3.8))
    ax = fig.subplots()
    x = np.arange(len(loop.grounds))
    walkers = shown_walkers(loop, ranked)
    for k, walker in enumerate(walkers):
        rate = 100 * _series(loop, walker, lambda s: s.rate)
        lo = 100 * _series(loop, walker, lambda s: s.rate_ci[0])
        hi = 100 * _series(loop, walker, lambda s: s.rate_ci[1])
        shift = 0.05 * (k - (len(walkers) - 1) / 2)  # the intervals side by side, not on top of each other
        colour = _colour(walkers, k)
        ax.errorbar(x + shift, rate, yerr=[rate - lo, hi - rate], marker="o", ms=4, lw=1.3, capsize=3,
                    color=colour, label=walker_name(walker))  # fmt: skip
    ax.set_xticks(x, [ground_label(loop, g) for g in loop.grounds], fontsize=8)
    ax.set_ylabel("walks that fell (%)", fontsize=9)
    ax.set_ylim(-3, 103)
    ax.set_xlim(-0.5, len(loop.grounds) - 0.5)
    ax.set_xlabel("ground (slope range; soft: kp 500–1,000 N/m)", fontsize=9)
    ax.set_title("Falls in the closed loop, 95 % Wilson intervals", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    return fig_scales.save(fig, path)


def speed_figure(path: Path, loop: Loop, ranked: list[Ranked]) -> Path:
    """Mean forward speed against the ground, a line per shown walker."""
    fig = Figure(figsize=(6.4, 3.4))
    ax = fig.subplots()
    x = np.arange(len(loop.grounds))
    walkers = shown_walkers(loop, ranked)
    for k, walker in enumerate(walkers):
        speed = _series(loop, walker, lambda s: s.speed)
        ax.plot(x, speed, marker="o", ms=4, lw=1.3, color=_colour(walkers, k), label=walker_name(walker))
    ax.set_xlim(-0.5, len(loop.grounds) - 0.5)
    ax.set_xticks(x, [ground_label(loop, g) for g in loop.grounds], fontsize=8)
    ax.set_ylabel("mean forward speed (m/s)", fontsize=9)
    ax.set_xlabel("ground (slope range; soft: kp 500–1,000 N/m)", fontsize=9)
    ax.set_title("Speed in the closed loop (a walk that fell: up to its fall)", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.3)
    return fig_scales.save(fig, path)
