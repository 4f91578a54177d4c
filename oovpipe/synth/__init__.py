"""Synthetic data: a numpy z-buffer renderer, backgrounds, camera trajectories."""
