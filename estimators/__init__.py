"""Terrain estimators that read the walker's sensor stream (the estimators issue builds them)."""
