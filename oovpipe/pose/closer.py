"""A closer look at each keypoint: a first pose puts the keypoints somewhere in the view; each one
in view gets its own close-up, a square ``zoom`` times smaller than the view centred where the
pose puts it, and the in-view network (s = 1) places it there again, its peak taken within a
small window round the close-up's centre (a periodic pattern repeats a point further off). The
pose is then solved again on those points. Where a first network is only pixels off, a close-up
shows each point at ``zoom`` times the pixels, and the window keeps each map to its own point.
For an object with a symmetry a close-up's map of the point or of its twin, whichever is higher
in the window, places it (the network labels twins by the picture); the pose's twin is decided
afterwards by the caller, as for any pose. It suits an object whose close-ups still tell each
point from the others (a printed pattern), not one whose corners look alike up close (ViSP's cube)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, affine_scale, apply_affine, crop_affine, in_image, project_ahead
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.heatmaps.onnx import images_to_input
from oovpipe.heatmaps.peaks import centroids
from oovpipe.objects import ObjectModel
from oovpipe.pose.solvers import solve_pnp_ransac


@dataclass(frozen=True)
class CloserConfig:
    zoom: float = 2.0            # a close-up's side is the view's over this
    window: float = 6.0          # heatmap px (at M = 128) round a close-up's centre where its peak may lie
    min_confidence: float = 0.25  # peak value a point needs to take part
    min_points: int = 4          # fewer placed points (or PnP inliers): the first pose stays
    ransac_px: float = 3.0       # PnP inlier threshold, close-up heatmap px (converted to frame px)


@dataclass(frozen=True)
class CloserLook:
    """The pose after the look (the first one where it did not take), the keypoints it placed
    ([n x 2] frame px, NaN where none) and how many of them the pose rests on."""

    pose: Pose
    points: np.ndarray
    used: int

    @property
    def took(self) -> bool:
        return self.used > 0


def view_side(A: np.ndarray, N: int) -> float:
    """The side in frame px of the N x N view that the affine ``A`` cuts from the frame."""
    return N / affine_scale(A)


def close_ups(net, image: np.ndarray, centres: np.ndarray, side: float, mask: np.ndarray | None = None):
    """The network's maps of squares of ``side`` frame px centred on ``centres`` [k x 2]: ([k x n x M x M],
    their affines [k x 2 x 3]). Pixels outside ``mask`` (what the view shows) are black, as beyond a frame."""
    N = net.N
    As = np.stack([crop_affine(c, side, N) for c in centres])
    flags = cv2.INTER_AREA if N / side < 1 else cv2.INTER_LINEAR
    crops = []
    for A in As:
        crop = cv2.warpAffine(image, A, (N, N), flags=flags)
        if mask is not None:
            crop[cv2.warpAffine(mask, A, (N, N), flags=cv2.INTER_NEAREST) == 0] = 0
        crops.append(crop)
    return net.run(images_to_input(np.stack(crops))), As


def windowed_peak(m: np.ndarray, centre: np.ndarray, radius: float) -> tuple[np.ndarray, float]:
    """The highest value of map ``m`` [M x M] within ``radius`` heatmap px of ``centre``, refined to
    sub-pixel as ``find_peaks`` does on the whole map round it (the window picks the peak; cut off
    by it, a blob's centroid would lean towards the centre): (x, y), value."""
    H, W = m.shape
    y, x = np.ogrid[:H, :W]
    near = (x - centre[0]) ** 2 + (y - centre[1]) ** 2 <= radius**2
    if not near.any():
        return np.array([np.nan, np.nan]), 0.0
    y0, x0 = divmod(int(np.argmax(np.where(near, m, -np.inf))), W)
    p, v = centroids(m[None], np.array([x0]), np.array([y0]))
    return p[0], float(v[0])


def look_closer(net, image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose, view: np.ndarray | None = None,
                cfg: CloserConfig = CloserConfig(), mask: np.ndarray | None = None, view_N: int | None = None) -> CloserLook:
    """``pose`` solved again on the in-view network ``net``'s close-ups of the keypoints it puts in
    the view: ``view`` the affine from the frame to the view's N x N square (``view_N``, default the
    network's N; None: the whole frame), ``mask`` the frame pixels the view shows."""
    kp, n = obj.keypoints, len(obj.keypoints)
    uv = project_ahead(camera, pose, kp)   # a point behind the camera is not in view (NaN)
    if view is None:
        inside, side = in_image(uv, camera.width, camera.height), float(min(camera.width, camera.height))
    else:
        vN = view_N or net.N
        inside, side = in_image(apply_affine(view, uv), vN, vN), view_side(view, vN)
    idx = np.flatnonzero(inside)
    points = np.full((n, 2), np.nan)
    if len(idx) < cfg.min_points:
        return CloserLook(pose, points, 0)
    centres = uv[idx]
    maps, As = close_ups(net, image, centres, side / cfg.zoom, mask)
    twin = obj.symmetry
    M = maps.shape[-1]
    radius = cfg.window * M / 128
    for j, k in enumerate(idx):
        look = Heatmaps(maps[j], net.s, net.N, As[j])
        m = maps[j, k] if twin is None else np.maximum(maps[j, k], maps[j, twin[k]])
        p, v = windowed_peak(m, look.to_heatmap(centres[j]), radius)
        if v >= cfg.min_confidence:
            points[k] = look.to_frame(p)
    placed = np.flatnonzero(np.isfinite(points[:, 0]))
    if len(placed) < cfg.min_points:
        return CloserLook(pose, points, 0)
    frame_px_per_heat_px = side / cfg.zoom / (net.s * M)
    found = solve_pnp_ransac(kp[placed], points[placed], camera.K, cfg.ransac_px * frame_px_per_heat_px,
                             guess=pose, prefer=pose, front=kp, min_inliers=cfg.min_points)
    if found is None:
        return CloserLook(pose, points, 0)
    return CloserLook(found[0], points, len(found[1]))
