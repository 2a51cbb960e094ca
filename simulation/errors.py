"""Errors a user can cause and fix; the CLI prints them as one line and exits with code 2."""

from pathlib import Path


class WalkbenchError(Exception):
    """Base class: a bad request or a bad file, never a bug."""


class ConfigError(WalkbenchError, ValueError):
    """A configuration value out of its range."""


class UnusableData(ConfigError):
    """Walks that hold nothing to learn from (every walk fell, or a split is empty): the config
    (ground too hard, walks too short, a gait that cannot walk it) is what to change."""


class DatasetError(WalkbenchError):
    """A dataset folder that is missing, incomplete or corrupt."""


class GenerationInterrupted(KeyboardInterrupt):
    """A dataset generation stopped by the user (Ctrl-C, SIGTERM): how many walks are kept, and where.

    A KeyboardInterrupt, so that it stops everything an interrupt stops; the CLI prints it as one line.
    """

    def __init__(self, kept: int, total: int, folder: Path):
        super().__init__(f"{kept} of {total} walks kept in {folder}")
        self.kept, self.total, self.folder = kept, total, folder
