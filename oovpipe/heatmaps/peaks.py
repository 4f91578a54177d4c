"""Heatmap peaks with sub-pixel refinement (numpy; shared by PnP, evaluation and training)."""

from __future__ import annotations

import numpy as np


def find_peaks(maps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[..., n, M, M] -> peaks [..., n, 2] (x, y heatmap px, sub-pixel by a 3x3 quadratic fit)
    and values [..., n] (the map maximum)."""
    *lead, M, W = maps.shape
    flat = maps.reshape(-1, M * W)
    idx = flat.argmax(1)
    y, x = np.divmod(idx, W)
    val = flat[np.arange(len(flat)), idx]
    r = np.arange(len(flat))
    m3 = maps.reshape(-1, M, W)

    def at(yy, xx):
        return m3[r, np.clip(yy, 0, M - 1), np.clip(xx, 0, W - 1)]

    c = val
    dx = np.where((x > 0) & (x < W - 1), (at(y, x + 1) - at(y, x - 1)) / 2, 0.0)
    dxx = np.where((x > 0) & (x < W - 1), at(y, x + 1) - 2 * c + at(y, x - 1), -1.0)
    dy = np.where((y > 0) & (y < M - 1), (at(y + 1, x) - at(y - 1, x)) / 2, 0.0)
    dyy = np.where((y > 0) & (y < M - 1), at(y + 1, x) - 2 * c + at(y - 1, x), -1.0)
    ox = np.clip(np.where(dxx < -1e-9, -dx / np.minimum(dxx, -1e-9), 0.0), -0.5, 0.5)
    oy = np.clip(np.where(dyy < -1e-9, -dy / np.minimum(dyy, -1e-9), 0.0), -0.5, 0.5)
    peaks = np.stack([x + ox, y + oy], axis=-1).reshape(*lead, 2)
    return peaks, val.reshape(lead)
