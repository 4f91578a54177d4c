"""Detection over positions and scales: where no prior pose says where the object is (the first
frame, after a loss, at a jump), the network looks at the frame's centre square and, when that
finds the object only weakly, at squares of smaller sides on a grid over the frame, batched in
one run. A network sees the object at the scale it was trained at only in a square sized to the
object: a small object away from the centre (the cube across ~70 px of a 640 x 480 frame) is a
few input pixels of the centre square, and found only by a small square around it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from oovpipe.errors import UserError
from oovpipe.frame import Frame
from oovpipe.geometry import affine_scale, apply_affine, crop_affine, invert_affine
from oovpipe.heatmaps.base import Heatmapper, Heatmaps, input_affine, object_crop


@dataclass(frozen=True)
class SearchConfig:
    """``scales``: the sides of the squares looked at, as fractions of the frame's shorter side; 1 is
    the centre square (the only look of ``scales=1``), each smaller one a grid of squares over the
    whole frame, neighbours overlapping by ``overlap`` of the side. ``accept``: the score
    (``score``) from which the search stops, after the centre square (a big central object costs
    one run, as before) or after a scale's grid (smaller squares are not looked at); ``refine``:
    the best square is looked at once more as the tracker crops around an object (``object_crop``
    of its peaks), kept where it scores higher. ``narrow``: where a grid's best squares stand out
    (score at least ``narrow_lead`` above the grid's median), the next smaller scale looks only at
    squares centred inside its ``narrow`` best (0: every square of every grid)."""

    scales: tuple[float, ...] = (1.0, 0.5, 0.25)
    overlap: float = 0.5
    accept: float = 0.5
    refine: bool = True
    narrow: int = 2
    narrow_lead: float = 0.2

    def __post_init__(self):
        if not self.scales or any(not 0 < s <= 1 for s in self.scales):
            raise UserError(f"search.scales {self.scales}: give sides in (0, 1] of the frame's shorter side, e.g. 1,0.5,0.25")
        if not 0 <= self.overlap < 1:
            raise UserError(f"search.overlap {self.overlap}: give a share of the side in [0, 1)")
        if self.narrow < 0:
            raise UserError(f"search.narrow {self.narrow}: give how many squares the next scale looks inside (0: all)")


def score(heat: Heatmaps) -> float:
    """How clearly the maps see the object: the mean of the maps' peak values. A square that holds
    the object at a trained scale has a clear peak for every keypoint; one beside it, or one in
    which the object is a few pixels, has weak ones."""
    return float(heat.maps.reshape(len(heat.maps), -1).max(1).mean())


def grid_crops(width: int, height: int, N: int, scale: float, overlap: float) -> list[np.ndarray]:
    """Frame px -> input px affines of the squares of side ``scale`` times the shorter side, on a grid
    covering the frame, neighbours overlapping by ``overlap`` of the side; ``scale`` 1: the centre
    square (``input_affine``)."""
    side = scale * min(width, height)
    if scale >= 1:
        return [input_affine(width, height, N)]
    step = side * (1 - overlap)

    def centres(length: int) -> np.ndarray:
        n = max(1, math.ceil((length - side) / step - 1e-9) + 1)
        return np.linspace(side / 2 - 0.5, length - side / 2 - 0.5, n) if n > 1 else np.array([(length - 1) / 2])

    return [crop_affine(np.array([x, y]), side, N) for y in centres(height) for x in centres(width)]


def _square(A: np.ndarray, N: int) -> tuple[np.ndarray, float]:
    """A square crop's centre (frame px) and side (frame px) from its frame -> input affine."""
    return apply_affine(invert_affine(A), np.array([(N - 1) / 2, (N - 1) / 2])), N / affine_scale(A)


def _box(c: np.ndarray, side: float) -> np.ndarray:
    return np.array([c[0] - side / 2, c[1] - side / 2, c[0] + side / 2, c[1] + side / 2])


def _inside(p: np.ndarray, box: np.ndarray) -> bool:
    return bool(box[0] <= p[0] <= box[2] and box[1] <= p[1] <= box[3])


def run_crops(net: Heatmapper, frame: Frame, affines: list[np.ndarray]) -> list[Heatmaps]:
    """The network's maps of each square, batched in one run where the network takes a batch
    (``OnnxHeatmapper.many``; the shipped models' batch dimension is dynamic)."""
    many = getattr(net, "many", None)
    return many(frame, affines) if many is not None else [net(frame, A) for A in affines]


def detect(net: Heatmapper, frame: Frame, cfg: SearchConfig = SearchConfig(),
           seen: Heatmaps | None = None, extent: float = 0.0) -> Heatmaps:
    """The maps of the square that sees the object best (``score``), with its affine.

    :param net: the network (any heatmapper: ``__call__(frame, A)``).
    :param seen: maps of this frame already made (the square around the prior pose, or the centre
        square): a candidate beside the others, and not run again where it is the centre square.
    :param extent: the object's size in frame px as last seen (at a jump): grids of squares
        smaller than it are not searched (a jump moves a hand-held object more than it scales
        it; a close-up, larger than the frame, gets the centre square alone, as before).
    """
    W, H = frame.camera.width, frame.camera.height
    centre_A = input_affine(W, H, net.N)
    if seen is not None and np.allclose(seen.A, centre_A):
        centre = seen
    else:
        centre = net(frame, centre_A)
    best, best_score = centre, score(centre)
    if best_score >= cfg.accept:
        return best
    if seen is not None and seen is not centre and score(seen) > best_score:
        best, best_score = seen, score(seen)
    scales = [s for s in cfg.scales if s < 1 and s * min(W, H) >= extent]
    within: list[np.ndarray] = []   # the frame boxes (x0, y0, x1, y1) the next scale looks inside
    for s in sorted(scales, reverse=True):   # larger squares first: fewer of them
        crops = grid_crops(W, H, net.N, s, cfg.overlap)
        if within:
            crops = [A for A in crops if any(_inside(_square(A, net.N)[0], box) for box in within)]
        heats = run_crops(net, frame, crops)
        scores = np.array([score(h) for h in heats])
        k = int(np.argmax(scores))
        if scores[k] > best_score:
            best, best_score = heats[k], float(scores[k])
        if best_score >= cfg.accept:
            break
        top = np.argsort(-scores)[:cfg.narrow]
        stand_out = cfg.narrow > 0 and scores[top].min() >= np.median(scores) + cfg.narrow_lead
        within = [_box(*_square(heats[i].A, net.N)) for i in top] if stand_out else []
    if cfg.refine and best is not centre:
        p, _ = best.peaks()
        again = net(frame, object_crop(p, W, H, net.N))
        if score(again) > best_score:
            best = again
    return best
