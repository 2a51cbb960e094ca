"""``bench data show``: pictures of a dataset, like the thesis's Fig. 1.1 and Fig. 1.2, and a GIF.

Fig. 1.1 is drawn from the stored samples. The walker pictures (Fig. 1.2 and the GIF) need body
poses, which the dataset does not store: the walk is simulated again from the manifest's config
and seed, which reproduces it exactly (the same samples, checked against the stored ones). A walk
walked by a model's gait (``controller`` ``estimated``, or one an aggregate added) cannot be
replayed without that model: its dataset gets ``features.png`` alone, and ``log`` says why.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import outputs
from .config import DatasetConfig, from_dict
from .dataset import MAX_SECONDS, SPLITS, load_split, verify
from .errors import ConfigError, DatasetError
from .replace import new_file

FEATURES_SHOWN = ("torso_vx", "torso_angle", "r_upper_leg_angvel", "r_foot_force5", "l_foot_force5")


def _replay(manifest: dict, index: int, seconds: float):
    """Simulate one walk of a dataset again, recording poses and foot forces at every sample."""
    from .belief import gait_belief
    from .frames import FrameRecorder
    from .terrain import walk_terrain
    from .walking import simulate

    config = from_dict(DatasetConfig, manifest["config"])
    terrain = walk_terrain(config.sim.terrain, config.seconds, config.seed, index)
    record = FrameRecorder(config.sim.body)
    belief = gait_belief(config.controller)
    walk = simulate(config.sim, terrain, min(seconds, config.seconds), record=record, belief=belief)
    return terrain, record.frames, walk


def _draw_walker(ax, terrain, frame, x_window=2.0, force_scale=0.004):
    points = frame["points"]
    hip = points["hip"]
    xs = np.linspace(hip[0] - x_window, hip[0] + x_window, 200)
    ax.plot(xs, terrain.height(xs), color="saddlebrown", lw=2)
    ax.plot(*np.stack([hip, points["neck"]]).T, color="black", lw=5)
    for side, color in (("r", "tab:red"), ("l", "tab:blue")):
        leg = points[side]
        chain = np.stack([hip, leg["knee"], leg["ankle"], leg["sole"][-1], leg["sole"][0], leg["ankle"]])
        ax.plot(*chain.T, color=color, lw=3)
        forces = frame["forces"][0 if side == "r" else 1]
        for (x, z), (fx, fz) in zip(leg["sole"], forces):
            if fx or fz:
                ax.plot([x, x + force_scale * fx], [z, z + force_scale * fz], color="deepskyblue", lw=1)
    ax.set_xlim(hip[0] - 0.9, hip[0] + 0.9)
    ax.set_ylim(hip[1] - 1.1, hip[1] + 0.7)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _not_replayable(manifest: dict, index: int) -> str | None:
    """Why walk ``index`` of a dataset cannot be simulated again from its manifest, or None."""
    added = manifest.get("aggregate", {}).get("added", {})
    if isinstance(added, dict) and index >= int(added.get("episode_offset", index + 1)):
        return f"walk {index} was added from another dataset ({added.get('key')})"
    if manifest["config"].get("controller") == "estimated":
        return "its walks were walked by a model's estimate, which the dataset does not hold"
    return None


def show(folder, out=None, *, split: str = "test", gif_seconds: float = 6.0, log=None) -> list[Path]:
    """Write ``features.png``, ``walker.png`` and ``walk.gif`` for the first walk of ``split``
    (``features.png`` alone for a walk that cannot be replayed; ``log(message)`` says why)."""
    if isinstance(gif_seconds, bool) or not isinstance(gif_seconds, (int, float)) or not 0 < gif_seconds <= MAX_SECONDS:
        raise ConfigError(f"gif-seconds must be in (0, {MAX_SECONDS:.0f}], got {gif_seconds}")
    if split not in SPLITS:
        raise DatasetError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
    folder = Path(folder)
    manifest = verify(folder)  # checksums and schema: the pictures are of the data as written
    target = Path(out) if out is not None else folder / "figures"
    what = "--out" if out is not None else "the figures folder"
    outputs.claim(target, outputs.FIGURES, what)  # never through a link, never over a file of the user's
    frame = load_split(folder, split)
    if frame.empty:
        raise DatasetError(f"{folder}/{split}.parquet has no samples")
    out = outputs.start(target, outputs.FIGURES, what)
    index = int(frame["episode"].iloc[0])
    walk = frame[frame["episode"] == index]
    written = [_features_figure(out, walk, manifest, f"Features and labels of walk {index} ({split})")]
    why = _not_replayable(manifest, index)
    if why is not None:
        if log is not None:
            log(f"no walker pictures: {why}")
        return written
    terrain, frames, replay = _replay(manifest, index, gif_seconds)
    stored = walk[walk["t"] <= replay.t[-1] + 1e-9]
    if len(replay.t) >= len(stored) and not np.allclose(
        replay.features[: len(stored)],
        stored[[f["name"] for f in manifest["features"]]].to_numpy(),
        rtol=1e-5,
        atol=1e-4,
    ):
        raise DatasetError(f"walk {index} does not replay to the stored samples (made by other code?)")
    written.append(_walker_figure(out, terrain, frames, index))
    written.append(_walk_gif(out, terrain, frames, index))
    return written


def _new_figure(figsize: tuple[float, float]):
    """A figure on its own Agg canvas: no pyplot state, no process-wide backend switch."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _features_figure(out: Path, walk, manifest: dict, title: str) -> Path:
    """Fig. 1.1: chosen features of one walk against time, with its labels."""
    units = {f["name"]: f["unit"] for f in manifest["features"]}
    fig = _new_figure((9, 11))
    axes = fig.subplots(len(FEATURES_SHOWN) + 2, 1, sharex=True)
    for ax, name in zip(axes, FEATURES_SHOWN):
        ax.plot(walk["t"], walk[name], lw=0.8)
        ax.set_ylabel(f"{name}\n[{units[name]}]", fontsize=8)
    axes[-2].plot(walk["t"], walk["slope"], color="tab:red")
    axes[-2].set_ylabel("slope [deg]", fontsize=8)
    axes[-1].plot(walk["t"], walk["compliance"], color="tab:green")
    axes[-1].set_ylabel("stiffness kp\n[N/m]", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    path = out / "features.png"
    _save(out, path, lambda temporary: fig.savefig(temporary, dpi=90))
    return path


def _walker_figure(out: Path, terrain, frames: list[dict], index: int) -> Path:
    """Fig. 1.2: the walker at six instants of the replayed walk, its foot forces drawn."""
    picks = np.linspace(0, len(frames) - 1, 6).astype(int)
    fig = _new_figure((10, 6.5))
    axes = fig.subplots(2, 3)
    for ax, k in zip(axes.ravel(), picks):
        _draw_walker(ax, terrain, frames[k])
        ax.set_title(f"t = {frames[k]['t']:.2f} s, state {frames[k]['state']}", fontsize=9)
    fig.suptitle(f"Walk {index}: the walker and its foot forces (blue)")
    fig.tight_layout()
    path = out / "walker.png"
    _save(out, path, lambda temporary: fig.savefig(temporary, dpi=90))
    return path


def _walk_gif(out: Path, terrain, frames: list[dict], index: int) -> Path:
    """The replayed walk as an animation at 15 frames a second."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    fig = _new_figure((5, 4))
    ax = fig.subplots()
    step = 2  # 15 frames a second

    def draw(k):
        ax.clear()
        _draw_walker(ax, terrain, frames[k])
        ax.set_title(f"walk {index}, t = {frames[k]['t']:.2f} s", fontsize=9)

    animation = FuncAnimation(fig, draw, frames=range(0, len(frames), step))
    path = out / "walk.gif"
    _save(out, path, lambda temporary: animation.save(temporary, writer=PillowWriter(fps=15), dpi=60))
    return path


def _save(folder: Path, path: Path, write) -> None:
    """``write(temporary)``, renamed to ``path`` (never through a link) and recorded as walkbench's."""
    if not outputs.may_write(folder, path.name):  # changed since the folder was claimed
        raise ConfigError(f"{path} is not walkbench's any more (changed while the figures were drawn); left it")
    with new_file(path) as temporary:
        write(temporary)
    outputs.record(folder, outputs.FIGURES, path)
