"""Finished walks kept on disk while a dataset is generated, so that an interrupted run resumes.

Each walk is one ``walk-<index>.npz`` file in a folder keyed by the dataset's config key, written
atomically (a temporary name, then a rename) by the process that collects the results, as each
walk arrives. A rerun of the same config loads the walks that are there, checks each one (it loads,
it is the walk its name says, its arrays have the right shapes) and simulates only the rest; a walk
that fails the check is simulated again. The arrays are stored as they are, so a resumed dataset
has the same bytes, and the same content hash, as one made in a single run.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from . import outputs
from .replace import new_file

#: The arrays of a walk (``simulate_walk``'s result), all with one row a sample.
ARRAYS = ("features", "labels", "t", "hip_x", "segment", "boundary_dist", "fsm_state", "label_seen", "stance_labels")
#: The scalars of a walk, kept as JSON beside the arrays (``fall_time`` may be None).
SCALARS = ("episode", "fell", "fall_time", "distance", "sim_seconds")


class WalkStore:
    """The finished walks of one dataset config: one ``.npz`` file a walk in ``folder``."""

    def __init__(self, folder: Path, n_features: int, n_labels: int):
        self.folder = Path(folder)
        self.n_features = n_features
        self.n_labels = n_labels

    def path(self, index: int) -> Path:
        return self.folder / f"walk-{index:05d}.npz"

    def save(self, walk: dict) -> None:
        """Write one finished walk (atomically: a torn file never has the final name), recorded in the
        folder's marker; never over a file walkbench did not write."""
        if outputs.read_record(self.folder) is None:
            self.open()
        target = self.path(int(walk["episode"]))
        if not outputs.may_write(self.folder, target.name):
            return  # a file there that walkbench did not write (or that was changed since): left, the walk not kept
        scalars = {k: _plain(walk[k]) for k in SCALARS}
        with new_file(target) as temporary, open(temporary, "wb") as handle:
            np.savez(handle, scalars=np.array(json.dumps(scalars)), **{k: walk[k] for k in ARRAYS})
        outputs.record(self.folder, outputs.WALKS, target)

    def open(self) -> None:
        """Claim the folder as walkbench's walk cache before any walk is simulated: one a user put
        there, or an older walkbench left without a record of its files, is refused now."""
        outputs.start(self.folder, outputs.WALKS, "the walk cache")

    def load(self, index: int) -> dict | None:
        """Walk ``episode`` if a sound copy is kept, else None (a broken file is removed)."""
        path = self.path(index)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                walk = {k: data[k] for k in ARRAYS}
                walk.update(json.loads(str(data["scalars"][()])))
        except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile, json.JSONDecodeError, EOFError):
            walk = None
        if walk is None or not self._sound(walk, index):
            if outputs.may_write(self.folder, path.name):
                path.unlink(missing_ok=True)  # a broken walk walkbench wrote: simulated again
            return None
        return walk

    def _sound(self, walk: dict, index: int) -> bool:
        if set(walk) != set(ARRAYS) | set(SCALARS) or walk["episode"] != index:
            return False
        n = len(walk["t"])
        if walk["features"].shape != (n, self.n_features):
            return False
        if walk["labels"].shape != (n, self.n_labels) or walk["stance_labels"].shape != (n, self.n_labels):
            return False
        return all(walk[k].shape == (n,) for k in ARRAYS if k not in ("features", "labels", "stance_labels"))

    def load_all(self, indices) -> dict[int, dict]:
        """Every sound kept walk among ``indices``, by index."""
        found = {}
        for index in indices:
            walk = self.load(index)
            if walk is not None:
                found[index] = walk
        return found

    def count(self) -> int:
        return len(list(self.folder.glob("walk-*.npz"))) if self.folder.is_dir() else 0

    def remove(self) -> list[str]:
        """Remove the folder once the dataset is written: what walkbench wrote there (the rest, left, is returned)."""
        return outputs.remove(self.folder)


def _plain(value):
    """A JSON-able scalar with the same value (numpy scalars become Python ones)."""
    if value is None or isinstance(value, (bool, int, float)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    return float(value)
