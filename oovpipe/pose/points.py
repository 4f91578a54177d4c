"""Frame-to-frame points on the model's surface, as ViSP's hybrid tracker pairs its moving edges
with KLT points: corners found in the previous frame on the object's pixels, lifted onto the mesh
by the previous pose and its z-buffer, followed into this frame by pyramidal Lucas-Kanade (kept
where the flow back lands where it started), and the pose solved robustly (RANSAC PnP) on them.
Where the edges leave a motion free (a face seen straight on turns about its normal's neighbours
with little change of outline), the texture's points still hold it."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, rotation_deg
from oovpipe.objects import ObjectModel
from oovpipe.raster import rasterise


@dataclass(frozen=True)
class PointsConfig:
    """Up to ``max_points`` corners (Shi-Tomasi ``quality`` of the best, ``spacing_px`` apart) on the
    object's pixels at least ``margin_px`` inside its outline (a corner on the outline is half
    background, which moves otherwise); Lucas-Kanade in ``window_px`` windows over ``levels``
    pyramid levels, a point kept where the flow back lands within ``back_px``; RANSAC PnP at
    ``ransac_px``. The pose stands on ``min_points`` inliers and a turn of at most ``max_turn_deg``
    from the previous frame's; the filter's step also keeps its estimate where the heatmaps hold
    the points' pose less than ``keep_score`` times as well."""

    max_points: int = 300
    quality: float = 0.01
    spacing_px: float = 6.0
    margin_px: int = 4
    window_px: int = 21
    levels: int = 3
    back_px: float = 0.5
    ransac_px: float = 0.5
    min_points: int = 12
    max_turn_deg: float = 15.0
    keep_score: float = 0.5


@dataclass(frozen=True)
class PointFit:
    """``pose``: the pose the points give, or None (too few, or too far a turn); ``found``: corners
    found in the previous frame; ``followed`` [k x 2]: where those that were followed are in this
    frame (px); ``kept`` [k] bool: the inliers of the pose among them."""

    pose: Pose | None
    found: int
    followed: np.ndarray
    kept: np.ndarray


def _gray(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def surface_points(gray: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose,
                   cfg: PointsConfig = PointsConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Corners of ``gray`` on the object's pixels at ``pose`` and the mesh points under them:
    ([k x 2] px float32, [k x 3] object frame, m)."""
    face, _, depth = rasterise(obj.mesh, camera, pose, with_uv=False)
    mask = (face >= 0).astype(np.uint8)
    if cfg.margin_px > 0:
        mask = cv2.erode(mask, np.ones((2 * cfg.margin_px + 1,) * 2, np.uint8))
    if not mask.any():
        return np.zeros((0, 2), np.float32), np.zeros((0, 3))
    # the corners within the object's box (and a border beyond the corner filter's reach): the
    # same corners as over the whole frame, at a fraction of its cost
    bx, by, bw, bh = cv2.boundingRect(mask)
    x0, y0 = max(bx - 8, 0), max(by - 8, 0)
    x1, y1 = min(bx + bw + 8, camera.width), min(by + bh + 8, camera.height)
    found = cv2.goodFeaturesToTrack(np.ascontiguousarray(gray[y0:y1, x0:x1]), cfg.max_points, cfg.quality,
                                    cfg.spacing_px, mask=np.ascontiguousarray(mask[y0:y1, x0:x1]))
    if found is None:
        return np.zeros((0, 2), np.float32), np.zeros((0, 3))
    px = found.reshape(-1, 2).astype(np.float32) + np.array([x0, y0], np.float32)
    ix = np.clip(np.round(px).astype(int), 0, [camera.width - 1, camera.height - 1])
    z = depth[ix[:, 1], ix[:, 0]].astype(np.float64)
    ok = np.isfinite(z)
    ray = np.linalg.solve(camera.K, np.c_[px[ok], np.ones(ok.sum())].T).T          # [k x 3], z = 1
    cam_pts = ray * z[ok, None]
    return px[ok], (cam_pts - pose.t) @ pose.R                                       # T_cam_obj inverted


def follow_points(prev_image: np.ndarray, image: np.ndarray, camera: Camera, obj: ObjectModel, prev_pose: Pose,
                  cfg: PointsConfig = PointsConfig()) -> PointFit:
    """The object's pose in ``image`` from its surface points in ``prev_image`` (seen at
    ``prev_pose``, T_cam_obj) followed into it; both images of ``camera`` (pinhole)."""
    from oovpipe.pose.solvers import solve_pnp_ransac

    prev, cur = _gray(prev_image), _gray(image)
    px, pts3 = surface_points(prev, camera, obj, prev_pose, cfg)
    none = PointFit(None, len(px), np.zeros((0, 2)), np.zeros(0, bool))
    if len(px) < cfg.min_points:
        return none
    lk = {"winSize": (cfg.window_px, cfg.window_px), "maxLevel": cfg.levels,
          "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)}
    nxt, st, _ = cv2.calcOpticalFlowPyrLK(prev, cur, px.reshape(-1, 1, 2), None, **lk)
    back, st_back, _ = cv2.calcOpticalFlowPyrLK(cur, prev, nxt, None, **lk)
    nxt, back = nxt.reshape(-1, 2), back.reshape(-1, 2)
    good = (st.ravel() == 1) & (st_back.ravel() == 1) & (np.linalg.norm(back - px, axis=1) < cfg.back_px)
    inside = (nxt[:, 0] >= 0) & (nxt[:, 1] >= 0) & (nxt[:, 0] < camera.width) & (nxt[:, 1] < camera.height)
    good &= inside
    followed, pts3 = nxt[good].astype(np.float64), pts3[good]
    if len(followed) < cfg.min_points:
        return PointFit(None, len(px), followed, np.zeros(len(followed), bool))
    solved = solve_pnp_ransac(pts3, followed, camera.K, cfg.ransac_px, guess=prev_pose, prefer=prev_pose,
                              min_inliers=cfg.min_points)
    kept = np.zeros(len(followed), bool)
    if solved is None:
        return PointFit(None, len(px), followed, kept)
    pose, inliers = solved
    kept[inliers] = True
    if rotation_deg(pose.R, prev_pose.R) > cfg.max_turn_deg:
        return PointFit(None, len(px), followed, kept)
    return PointFit(pose, len(px), followed, kept)
