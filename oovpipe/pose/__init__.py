"""Pose stages: heatmaps -> camera pose. Each is one class with ``reset`` and ``__call__``."""
