"""PCK of heatmap peaks per visibility bin, for points inside and outside the input image."""

from __future__ import annotations

import numpy as np

from oovpipe.evaluate.bins import FRAMES
from oovpipe.geometry import canvas_to_input, in_image, scale_to_canvas
from oovpipe.heatmaps.peaks import find_peaks


def on_canvas(keypoints_in: np.ndarray, s: float, N: int, M: int) -> np.ndarray:
    shape = keypoints_in.shape
    return in_image(scale_to_canvas(keypoints_in.reshape(-1, 2), s, N, M), M, M).reshape(shape[:-1])


def peak_errors(maps: np.ndarray, kp_in: np.ndarray, s: float, N: int) -> tuple[np.ndarray, np.ndarray]:
    """maps [V x n x M x M], true input px [V x n x 2] -> errors [V x n] (input px) and peak values."""
    M = maps.shape[-1]
    peaks, vals = find_peaks(maps)
    pred = canvas_to_input(peaks, s, N, M)
    return np.linalg.norm(pred - kp_in, axis=-1), vals


def pck_table(err: np.ndarray, vals: np.ndarray, inside: np.ndarray, on_canvas: np.ndarray,
              vis: np.ndarray, N: int) -> list[dict]:
    """Rows per visibility bin: PCK@0.05 / @0.1 of N for in-image points and for out-of-image
    points that lie on the heatmap canvas, and the mean peak value of correct / wrong detections."""
    rows = []
    for label, sel in FRAMES.rows(vis):
        row = {"bin": label, "views": int(sel.sum())}
        for name, mask in (("in", inside), ("out", ~inside & on_canvas)):
            m = mask & sel[:, None]
            e = err[m]
            row[f"{name}_points"] = int(m.sum())
            row[f"{name}_pck05"] = float((e < 0.05 * N).mean()) if e.size else float("nan")
            row[f"{name}_pck10"] = float((e < 0.1 * N).mean()) if e.size else float("nan")
        m = (inside | on_canvas) & sel[:, None]
        ok = err < 0.1 * N
        row["peak_correct"] = float(vals[m & ok].mean()) if (m & ok).any() else float("nan")
        row["peak_wrong"] = float(vals[m & ~ok].mean()) if (m & ~ok).any() else float("nan")
        rows.append(row)
    return rows
