"""``bench walk``'s pictures: the walker with its estimate, as in the thesis's Fig. 1.2, as a GIF.

Top: the walker on the ground (``walkbench.simulation.show``'s drawing: right leg red, left leg blue, each
sole vertex's contact force a light blue line), with each foot's summed contact force as a green
arrow from its centre of pressure, to the scale of the arrow in the corner. Below: each target's estimate (blue,
with its sigma band where the estimator has one; none on a walk with no run) and the terrain-aware
controller's belief (green, dashed; none when blind) against the truth (red) over the walk, a
cursor at the frame's time, the values at the cursor as circles (red the truth, blue the
estimate, as in Fig. 1.2). Everything drawn comes from the walk's record; nothing is computed
here but the arrows' geometry.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from walkbench.simulation import outputs
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.figure_text import literal
from walkbench.simulation.replace import new_file
from walkbench.simulation.show import _draw_walker
from walkbench.simulation.vocabulary import QUANTITIES

#: Summed foot force arrows: metres of arrow a newton, and the force of the scale bar.
ARROW_M_PER_N = 0.2 / 500.0
SCALE_BAR_N = 500.0
#: Each sole vertex's force line (``walkbench.simulation.show``'s scale): metres a newton.
VERTEX_M_PER_N = 0.0015
#: Frames a second of the GIF and its resolution.
FPS = 10
DPI = 72
#: Metres of ground shown either side of the hip.
HALF_WIDTH_M = 1.3
ARROW_COLOUR = "tab:green"
BELIEF_COLOUR = "tab:green"
#: How a target's values are written in the titles (``compliance`` is kp in N/m: whole newtons).
VALUE_FORMATS = {"slope": "{:.1f}", "compliance": "{:.0f}"}


def _foot_arrows(ax, frame: dict) -> None:
    """Each touching foot's summed contact force, drawn from its centre of pressure."""
    for k, side in enumerate(("r", "l")):
        forces = np.asarray(frame["forces"][k], np.float64)  # (V, 2) N, (fx, fz) a sole vertex
        normal = np.clip(forces[:, 1], 0.0, None)
        if normal.sum() <= 0.0:
            continue
        sole = np.asarray(frame["points"][side]["sole"], np.float64)  # (V, 2) m
        centre = (sole * normal[:, None]).sum(axis=0) / normal.sum()
        tip = centre + ARROW_M_PER_N * forces.sum(axis=0)
        ax.annotate(
            "",
            xy=tuple(tip),
            xytext=tuple(centre),
            arrowprops={
                "arrowstyle": "-|>",
                "color": ARROW_COLOUR,
                "lw": 2.5,
                "alpha": 0.85,
                "shrinkA": 0,
                "shrinkB": 0,
            },
        )


def _scale_bar(ax) -> None:
    """The force arrows' scale in the top-left corner, and what the colours mean under the panel."""
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    start = (x0 + 0.04 * (x1 - x0), y1 - 0.08 * (y1 - y0))
    end = (start[0] + ARROW_M_PER_N * SCALE_BAR_N, start[1])
    ax.annotate("", xy=end, xytext=start, arrowprops={"arrowstyle": "-|>", "color": ARROW_COLOUR, "lw": 2.5})
    ax.text(end[0] + 0.05, end[1], f"arrow: {SCALE_BAR_N:.0f} N", va="center", fontsize=7)
    ax.set_xlabel(
        f"legs: right red, left blue; green arrow: a foot's total force;\n"
        f"light blue: each sole vertex's force ({0.1 / VERTEX_M_PER_N:.0f} N = 0.1 m)",
        fontsize=7,
    )


def _value(target: str, value: float) -> str:
    return VALUE_FORMATS.get(target, "{:.3g}").format(value) if np.isfinite(value) else "-"


class WalkAnimation:
    """The figure of one walk, redrawn frame by frame (``draw(k)`` for sample ``k``)."""

    def __init__(self, walk: Any, *, size: tuple[float, float] = (6.4, 6.6), dpi: int = DPI):
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.walk = walk
        self.table = walk.estimates
        self.figure = Figure(figsize=size, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        n = len(walk.targets)
        heights = [2.6] + [1.0] * n
        grid = self.figure.add_gridspec(1 + n, 1, height_ratios=heights, hspace=0.45, top=0.9, bottom=0.07, left=0.14)
        self.walker = self.figure.add_subplot(grid[0])
        self.series = [self.figure.add_subplot(grid[1 + k]) for k in range(n)]
        t = self.table["t"].to_numpy()
        self.estimated = all(f"{target}_est" in self.table for target in walk.targets)
        self.cursors, self.truth_dots, self.estimate_dots = [], [], []
        for ax, target, unit in zip(self.series, walk.targets, walk.units):
            truth = self.table[target].to_numpy()
            ax.plot(t, truth, color="tab:red", lw=1.2, label="truth")
            if f"{target}_belief" in self.table:
                belief = self.table[f"{target}_belief"].to_numpy()
                ax.plot(t, belief, color=BELIEF_COLOUR, lw=1.0, ls="--", label=f"belief ({walk.controller})")
            if self.estimated:
                mean = self.table[f"{target}_est"].to_numpy()
                ax.plot(t, mean, color="tab:blue", lw=1.0, label="estimate")
                if f"{target}_sigma" in self.table:
                    std = self.table[f"{target}_sigma"].to_numpy()
                    ax.fill_between(t, mean - std, mean + std, color="tab:blue", alpha=0.25, lw=0, label="± σ")
                self.estimate_dots.append(ax.plot([t[0]], [mean[0]], "o", color="tab:blue", ms=6, mfc="none", mew=2)[0])
            self.cursors.append(ax.axvline(t[0], color="gray", lw=1))
            self.truth_dots.append(ax.plot([t[0]], [truth[0]], "o", color="tab:red", ms=6)[0])
            ax.set_ylabel(f"{QUANTITIES.get(target, target)}\n[{unit}]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.set_xlim(t[0], t[-1])
            ax.legend(loc="best", fontsize=6, ncol=4, framealpha=0.8)
        #: The artists that move from frame to frame in the lower panels.
        self.moving = [
            (ax, artist) for ax, *artists in zip(self.series, self.cursors, self.truth_dots) for artist in artists
        ]
        self.moving += [(ax, dot) for ax, dot in zip(self.series, self.estimate_dots)]
        if self.series:
            self.series[-1].set_xlabel("t [s]", fontsize=8)
        self.figure.suptitle(_title(walk), fontsize=9)
        literal(self.figure)  # a plugin's name with a "$" is drawn as written

    def frame_indices(self, fps: int = FPS) -> range:
        """The samples drawn at ``fps`` frames a second of simulated time."""
        t = self.table["t"].to_numpy()
        rate = (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else float(fps)
        return range(0, len(self.walk.frames), max(1, round(rate / fps)))

    def draw(self, k: int) -> None:
        frame = self.walk.frames[k]
        ax = self.walker
        ax.clear()
        _draw_walker(ax, self.walk.terrain, frame, force_scale=VERTEX_M_PER_N)
        _foot_arrows(ax, frame)
        hip_x = frame["points"]["hip"][0]
        hip_z = frame["points"]["hip"][1]
        ax.set_xlim(hip_x - HALF_WIDTH_M, hip_x + HALF_WIDTH_M)
        ax.set_ylim(hip_z - 1.05, hip_z + 0.8)
        _scale_bar(ax)
        row = self.table.iloc[min(k, len(self.table) - 1)]
        ax.set_title(f"t = {frame['t']:.2f} s\n" + ";  ".join(self._values(row)), fontsize=8)
        for cursor, truth_dot, target in zip(self.cursors, self.truth_dots, self.walk.targets):
            cursor.set_xdata([row["t"], row["t"]])
            truth_dot.set_data([row["t"]], [row[target]])
        for estimate_dot, target in zip(self.estimate_dots, self.walk.targets):
            estimate_dot.set_data([row["t"]], [row[f"{target}_est"]])

    def _values(self, row) -> list[str]:
        """Each target's truth at a sample, with the estimate (± σ) and the belief where there are."""
        parts = []
        for target, unit in zip(self.walk.targets, self.walk.units):
            told = []
            if self.estimated:
                estimate, sigma = row[f"{target}_est"], row.get(f"{target}_sigma", np.nan)
                told.append(
                    "estimate "
                    + _value(target, estimate)
                    + (f" ± {_value(target, sigma)}" if np.isfinite(sigma) else "")
                )
            if f"{target}_belief" in row:
                told.append("belief " + _value(target, row[f"{target}_belief"]))
            shown = f" ({', '.join(told)})" if told else ""
            parts.append(f"{QUANTITIES.get(target, target)} {_value(target, row[target])} {unit}{shown}")
        return parts


def _title(walk: Any) -> str:
    lag = f", {walk.summary.get('delay_s', 0):g} s late" if walk.summary.get("delay_s") else ""
    controller = f"controller {walk.controller}{lag}: a new walk, seed {walk.seed}"
    return f"{walk.estimator} ({walk.mode}) in the loop, {controller}" if walk.estimator else controller


def write_still(path: str | Path, walk: Any, k: int, *, dpi: int = DPI) -> Path:
    """One frame of the animation as a PNG (for a look at it)."""
    animation = WalkAnimation(walk, dpi=dpi)
    animation.draw(k)
    animation.figure.savefig(path, dpi=dpi)
    return Path(path)


def _gif_frames(drawing: WalkAnimation, indices: range) -> list:
    """The animation's frames as images, each drawn once: the still parts are rendered a single time
    and restored under every frame, then the walker panel and the cursors are drawn over them."""
    from PIL import Image

    canvas = drawing.canvas
    hidden = [drawing.walker, *(artist for _, artist in drawing.moving)]  # left out of the background
    for artist in hidden:
        artist.set_visible(False)
    canvas.draw()
    background = canvas.copy_from_bbox(drawing.figure.bbox)
    renderer = canvas.get_renderer()
    for artist in hidden:
        artist.set_visible(True)
    images = []
    for k in indices:
        drawing.draw(k)
        canvas.restore_region(background)
        drawing.walker.draw(renderer)
        for ax, artist in drawing.moving:
            ax.draw_artist(artist)
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
    return images


def write_walk_figure(folder: str | Path, walk: Any, *, fps: int = FPS, dpi: int = DPI) -> list[Path]:
    """Write ``walk.gif`` (and ``walk.mp4`` where ffmpeg is on PATH) into ``folder``; the paths written."""
    folder = Path(folder)
    drawing = WalkAnimation(walk, dpi=dpi)
    indices = drawing.frame_indices(fps)
    images = _gif_frames(drawing, indices)
    for name in ("walk.gif", "walk.mp4"):
        if not outputs.may_write(folder, name):
            raise ConfigError(f"{folder / name} is not walkbench's (put there during the walk?); left it")
    written = [folder / "walk.gif"]
    with new_file(written[0]) as temporary:
        images[0].save(
            temporary, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0
        )
    mp4 = folder / "walk.mp4"
    if shutil.which("ffmpeg"):
        from matplotlib.animation import FFMpegWriter

        writer = FFMpegWriter(fps=fps)
        with new_file(mp4) as temporary, writer.saving(drawing.figure, str(temporary), dpi):
            for k in indices:
                drawing.draw(k)
                writer.grab_frame()
        written.append(mp4)
    elif outputs.may_write(folder, mp4.name) and mp4.is_file():
        mp4.unlink()  # an earlier walk's video that walkbench wrote here: it would not match this walk
    outputs.record(folder, outputs.WALK, *written, mp4)
    return written
