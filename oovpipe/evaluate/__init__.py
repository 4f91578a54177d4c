"""Evaluation: keypoint accuracy of heatmaps, and the paper's pose-recovery experiment."""
