"""Heatmap peaks with sub-pixel refinement (numpy; shared by PnP, evaluation and training)."""

from __future__ import annotations

import numpy as np

RADIUS = 5  # the window of the centroid: the top half of a sigma-4 blob reaches 4.7 px


def find_peaks(maps: np.ndarray, radius: int = RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """[..., n, M, M] -> peaks [..., n, 2] (x, y heatmap px) and values [..., n] (the map maximum).

    Sub-pixel: the centroid of the map's top half (values above half the maximum, less that half)
    in a (2 radius + 1)^2 window round the maximum. On a network's blurry, slightly skewed blobs it
    is steadier than a 3 x 3 quadratic fit, and exact to ~0.01 px on a clean Gaussian."""
    *lead, M, W = maps.shape
    m3 = maps.reshape(-1, M, W)
    flat = m3.reshape(len(m3), -1)
    idx = flat.argmax(1)
    y, x = np.divmod(idx, W)
    peaks, val = centroids(m3, x, y, radius)
    return peaks.reshape(*lead, 2), val.reshape(lead)


def centroids(m3: np.ndarray, x: np.ndarray, y: np.ndarray, radius: int = RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """``find_peaks``' sub-pixel step round given maxima: maps [k x M x W] and the integer pixel
    (x[i], y[i]) of each map's chosen maximum -> peaks [k x 2] (x, y) and their values [k]."""
    M, W = m3.shape[-2:]
    val = m3[np.arange(len(m3)), y, x]
    off = np.arange(-radius, radius + 1)
    xs, ys = x[:, None] + off, y[:, None] + off                              # [k x w]
    okx, oky = (xs >= 0) & (xs < W), (ys >= 0) & (ys < M)
    win = m3[np.arange(len(m3))[:, None, None], np.clip(ys, 0, M - 1)[:, :, None], np.clip(xs, 0, W - 1)[:, None, :]]
    win = np.maximum(win - 0.5 * val[:, None, None], 0.0) * (oky[:, :, None] & okx[:, None, :])
    s = win.sum((1, 2))
    safe = np.where(s > 0, s, 1.0)
    cx = np.where(s > 0, (win.sum(1) * xs).sum(1) / safe, x)
    cy = np.where(s > 0, (win.sum(2) * ys).sum(1) / safe, y)
    return np.stack([cx, cy], axis=-1).astype(np.float64), val
