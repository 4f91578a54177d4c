"""The visible-fraction bins every table reports by, defined once: the paper's 0.1-wide grid from
0.3 to 1.0 for pose recovery (``compare``), and pairs of it for the frame-by-frame tables
(``track``, ``evaluate-heatmaps``), whose views are fewer per bin."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bins:
    """Bins between ascending ``edges``; a value equal to the last edge (1.0) goes in the top bin,
    one below the first edge in none (-1)."""

    edges: tuple[float, ...]

    @property
    def labels(self) -> list[str]:
        return [f"{lo:.1f}-{hi:.1f}" for lo, hi in zip(self.edges, self.edges[1:])]

    def __len__(self) -> int:
        return len(self.edges) - 1

    def of(self, visible) -> np.ndarray:
        """The bin index of each visible fraction (-1 below the first edge or NaN)."""
        v = np.asarray(visible, float)
        b = np.searchsorted(np.asarray(self.edges) + 1e-9, v, side="right") - 1
        b = np.minimum(b, len(self) - 1)
        b[~(v >= self.edges[0])] = -1
        return b

    def rows(self, visible, top_first: bool = True) -> list[tuple[str, np.ndarray]]:
        """(label, mask over ``visible``) per bin, most visible first by default (the tables' order)."""
        b = self.of(visible)
        out = [(label, b == i) for i, label in enumerate(self.labels)]
        return out[::-1] if top_first else out


PAPER = Bins(tuple(np.round(np.arange(0.3, 1.01, 0.1), 2)))   # 0.3-0.4 ... 0.9-1.0 (compare)
FRAMES = Bins((0.0, 0.2, 0.4, 0.6, 0.8, 1.0))                  # track and evaluate-heatmaps
