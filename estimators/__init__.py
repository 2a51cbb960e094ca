"""Terrain estimators that read the walker's sensor stream: the contract (``base``), the built-ins, the registry."""
