"""Errors a user can cause and fix; the CLI prints them as one line and exits with code 2."""


class WalkbenchError(Exception):
    """Base class: a bad request or a bad file, never a bug."""


class ConfigError(WalkbenchError, ValueError):
    """A configuration value out of its range."""


class DatasetError(WalkbenchError):
    """A dataset folder that is missing, incomplete or corrupt."""
