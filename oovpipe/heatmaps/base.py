"""``Heatmaps``: the maps and the one mapping between frame, network-input and heatmap pixels."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np

from oovpipe.frame import Frame
from oovpipe.geometry import apply_affine, canvas_to_input, crop_affine, in_image, invert_affine, scale_to_canvas
from oovpipe.heatmaps.peaks import find_peaks


def padded_maps(maps: np.ndarray, off: np.ndarray | None = None) -> np.ndarray:
    """[n x M x M] -> [n x (M + 2) x (M + 2)]: each map framed by one pixel of ``off[i]`` (0 without),
    what ``bilinear`` reads for a point off the map."""
    n, M = maps.shape[0], maps.shape[-1]
    out = np.empty((n, M + 2, M + 2), np.float64 if maps.dtype == np.float64 else np.float32)
    out[:] = 0.0 if off is None else np.asarray(off, out.dtype)[:, None, None]
    out[:, 1:-1, 1:-1] = maps
    return out


def framed_cells(x: np.ndarray, y: np.ndarray, Mp: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Heatmap px (x, y) [..., n] -> framed px on maps framed to Mp x Mp (``padded_maps``), a point
    off the map (or NaN) clamped onto the frame, and the cell (x0, y0) whose corner it reads from."""
    x = np.add(x, 1.0, dtype=np.float64)   # fmin/fmax send NaN to the frame
    np.fmax(np.fmin(x, Mp - 1.0, out=x), 0.0, out=x)
    y = np.add(y, 1.0, dtype=np.float64)
    np.fmax(np.fmin(y, Mp - 1.0, out=y), 0.0, out=y)
    return x, y, np.minimum(x.astype(np.intp), Mp - 2), np.minimum(y.astype(np.intp), Mp - 2)


def bilinear(padded: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear values of framed map i (``padded_maps``) at heatmap px (x, y) [..., n]: a point off
    the map (or NaN) reads the frame, and one within a pixel of its edge a blend of both."""
    return bilinear_cells(padded, *framed_cells(x, y, padded.shape[-1]))


def bilinear_cells(padded: np.ndarray, x: np.ndarray, y: np.ndarray, x0: np.ndarray, y0: np.ndarray) -> np.ndarray:
    """``bilinear`` at framed px (x, y) in cells (x0, y0) of ``padded`` (``framed_cells``); x, y and y0
    are overwritten: on a thousand particles the temporaries are most of the time."""
    n, Mp = padded.shape[0], padded.shape[-1]
    fx, fy = np.subtract(x, x0, out=x), np.subtract(y, y0, out=y)
    idx = y0
    idx *= Mp
    idx += x0 + np.arange(n) * (Mp * Mp)
    flat = padded.reshape(-1)
    v00, v01 = flat[idx], flat[idx + 1]
    idx += Mp
    v10, v11 = flat[idx], flat[idx + 1]
    v01 -= v00
    top = fx * v01
    top += v00
    v11 -= v10
    out = fx * v11
    out += v10
    out -= top
    out *= fy
    out += top
    return out


@dataclass(frozen=True)
class Heatmaps:
    """``maps``: [n x M x M] float32 in [0, 1]; ``s``: label scale; ``N``: input size;
    ``A``: 2x3 affine from frame px to network-input px. ``support``: further evidence terms, each
    (another network's maps of the same frame, the weight its values count with in ``evidence``),
    e.g. the in-view s = 1 network's in the close-ups (``SwitchingHeatmapper``); everything else
    reads these maps alone. ``role``: which of a composed heatmapper's networks made the maps."""

    maps: np.ndarray
    s: float
    N: int
    A: np.ndarray
    support: tuple[tuple[Heatmaps, float], ...] = ()
    role: str = "main"

    @property
    def M(self) -> int:
        return self.maps.shape[-1]

    def to_heatmap(self, pts_frame: np.ndarray) -> np.ndarray:
        """Frame px [..., 2] -> heatmap px (eq. 2 on the input px, times M/N)."""
        return scale_to_canvas(apply_affine(self.A, pts_frame), self.s, self.N, self.M)

    def to_frame(self, pts_heat: np.ndarray) -> np.ndarray:
        """Heatmap px [..., 2] -> frame px."""
        return apply_affine(invert_affine(self.A), canvas_to_input(pts_heat, self.s, self.N, self.M))

    def score_at(self, camera, pose, points: np.ndarray) -> float:
        """The mean of the maps at ``pose``'s projections of ``points`` [n x 3] (its keypoints): how
        well a pose explains these heatmaps, the score every stage reports."""
        from oovpipe.geometry import project

        return float(self.sample(project(camera, pose, points)[None])[0].mean())

    def sample(self, pts_frame: np.ndarray, maps: np.ndarray | None = None, off: np.ndarray | None = None) -> np.ndarray:
        """Bilinear values of map i at point i. ``pts_frame``: [P x n x 2] -> [P x n]; off-map
        points read 0, or ``off[i]`` for map i when given ([n]: what an off-canvas point is worth).
        ``maps``: other images on the same grid [n x M x M] (e.g. cost images) instead of the heatmaps."""
        if maps is None:
            padded = self._padded_off if off is not None and off is self._off else (
                self._padded_zero if off is None else padded_maps(self.maps, off))
        else:
            padded = padded_maps(maps, off)
        return self.sample_padded(pts_frame, padded)

    def sample_padded(self, pts_frame: np.ndarray, padded: np.ndarray) -> np.ndarray:
        """``sample`` on maps already framed by ``padded_maps`` (for many samples of one cost)."""
        return bilinear(padded, *self.heatmap_xy(pts_frame))

    def heatmap_xy(self, pts_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frame px [..., 2] -> heatmap px (x, y), each [...] (``to_heatmap`` as one affine)."""
        p = np.asarray(pts_frame, float)
        (a, b, c), (d, e, f) = self._frame_to_heatmap
        x, y = p[..., 0], p[..., 1]
        return a * x + b * y + c, d * x + e * y + f

    @cached_property
    def _frame_to_heatmap(self) -> np.ndarray:
        """``to_heatmap`` as one 2x3 affine (eq. 2 is affine too)."""
        o = self.to_heatmap(np.zeros((1, 2)))[0]
        L = self.s * self.M / self.N * np.asarray(self.A, float)[:, :2]
        return np.c_[L, o]

    def evidence(self, pts_frame: np.ndarray, off_canvas: bool = True, edge_band: float = 0.0) -> np.ndarray:
        """What the maps say about the points ``pts_frame`` [P x n x 2]: [P x n] values (an
        off-canvas point reads ``off_canvas()`` when asked, or with ``edge_band`` what
        ``framed_off`` says), and each support term's values times its weight beside them,
        [P x (1 + terms) n]."""
        p = np.asarray(pts_frame, float)
        return self.evidence_of_rays(np.eye(3), p[..., 0], p[..., 1], off_canvas, edge_band)   # frame px: K = I

    def evidence_of_rays(self, K: np.ndarray, x: np.ndarray, y: np.ndarray, off_canvas: bool = True,
                         edge_band: float = 0.0) -> np.ndarray:
        """``evidence`` of the points K (x, y, 1) [P x n] given on the normalised image plane
        (``geometry.rays_batch``): the camera and the frame-to-heatmap affine applied as one."""
        L = self._frame_to_heatmap
        H = L[:, :2] @ K[:2, :2]
        o = L[:, :2] @ K[:2, 2] + L[:, 2]
        h = bilinear(self.framed_off(edge_band) if off_canvas else self._padded_zero,
                     H[0, 0] * x + H[0, 1] * y + o[0], H[1, 0] * x + H[1, 1] * y + o[1])
        if not self.support:
            return h
        return np.concatenate([h, *(w * m.evidence_of_rays(K, x, y, off_canvas, edge_band) for m, w in self.support)],
                              axis=-1)

    def off_canvas(self) -> np.ndarray:
        """[n]: how much each map says its point lies off the canvas, 1 - its maximum. The labels
        of an off-canvas point are an empty map, so a network that sees nothing of a point
        outputs a weak one; an off-canvas projection then agrees with it, instead of reading 0."""
        return self._off

    @cached_property
    def _off(self) -> np.ndarray:
        return np.clip(1.0 - self.maps.reshape(len(self.maps), -1).max(1), 0.0, 1.0)

    @cached_property
    def _padded_zero(self) -> np.ndarray:
        return padded_maps(self.maps, None)

    @cached_property
    def _padded_off(self) -> np.ndarray:
        return padded_maps(self.maps, self._off)

    def framed_off(self, edge_band: float = 0.0) -> np.ndarray:
        """The maps framed by what an off-canvas point reads (``padded_maps``): ``off_canvas()``,
        or with ``edge_band`` (heatmap px at M = 128) and s < 1, at each frame pixel the larger of
        that and the map's highest value within the band inside the canvas edge beside it. A
        network puts a point that lies just beyond its canvas on the canvas edge, so a projection
        beyond the edge reads that edge evidence instead of being drawn onto the canvas by it.
        The in-view s = 1 network's maps (their edge is the image's) keep the plain frame."""
        b = int(round(edge_band * self.M / 128))
        if b <= 0 or self.s >= 1:
            return self._padded_off
        cache = self.__dict__.setdefault("_framed_off", {})
        if b not in cache:
            m, out = self.maps, padded_maps(self.maps, self._off)
            top, bottom, left, right = (out[:, 0, 1:-1], out[:, -1, 1:-1], out[:, 1:-1, 0], out[:, 1:-1, -1])
            for k in range(min(b, self.M)):   # row by row: a max over a few strided columns is slow
                np.maximum(top, m[:, k, :], out=top)
                np.maximum(bottom, m[:, -1 - k, :], out=bottom)
                np.maximum(left, m[:, :, k], out=left)
                np.maximum(right, m[:, :, -1 - k], out=right)
            cache[b] = out
        return cache[b]

    def peaks(self) -> tuple[np.ndarray, np.ndarray]:
        """Sub-pixel peaks of every map in frame px [n x 2], and the peak values [n]."""
        p, v = find_peaks(self.maps)
        return self.to_frame(p), v


def input_affine(width: int, height: int, N: int) -> np.ndarray:
    """Frame px -> input px: the centred square of side min(width, height), scaled to N x N.
    What falls outside it is out of view for the network, and predicted on the canvas."""
    return crop_affine(np.array([(width - 1) / 2, (height - 1) / 2]), min(width, height), N)


def object_crop(pts_frame: np.ndarray, width: int, height: int, N: int, fill: float = 0.6,
                min_side: float = 0.3, part: bool = False) -> np.ndarray:
    """Frame px -> input px while the whole object is in the frame (``pts_frame``: its keypoints
    projected under the previous pose): a square around it, sized so that it spans ``fill`` of the
    input as in training (the object across 0.8 of the input at zoom 1), at least ``min_side`` and at
    most the frame's shorter side, kept inside the frame. A far object is seen larger than in the
    fixed centre square, and a wide one (a screen or keyboard at arm's length) whole instead of cut
    at the square's edges. Otherwise (a close-up) the centre square, as training's close-ups are.
    ``part``: with the object partly out of the frame, the same square around its points in the
    frame instead (none in it: the centre square), for the in-view s = 1 network, which places only
    what it sees (what each choice tracked is in docs/experiments.md).
    Points behind the camera count as out of the frame (NaN)."""
    S = min(width, height)
    p = np.asarray(pts_frame, float)
    inside = in_image(p, width, height)  # the image's own bounds (pixel edges); NaN: outside
    if not inside.all():
        if not part or not inside.any():
            return input_affine(width, height, N)
        p = p[inside]
    lo, hi = p.min(0), p.max(0)
    side = float(np.clip(np.max(hi - lo) / fill, min_side * S, S))
    half = side / 2
    c = np.clip((lo + hi) / 2, half - 0.5, [width - 0.5 - half, height - 0.5 - half])
    return crop_affine(c, side, N)


class Heatmapper(Protocol):
    """Maps one frame to heatmaps through the 2x3 affine ``A`` (frame px -> input px), by default
    ``input_affine`` (the centred square)."""

    s: float
    N: int
    keypoint_names: tuple[str, ...]

    def __call__(self, frame: Frame, A: np.ndarray | None = None) -> Heatmaps: ...
