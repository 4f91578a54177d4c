"""Heatmaps and the heatmappers that make them from frames (ONNX Runtime, torch, oracle)."""
