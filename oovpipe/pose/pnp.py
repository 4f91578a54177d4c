"""``pnp``: sub-pixel heatmap peaks (including predicted out-of-view points) -> RANSAC PnP
(SQPnP) -> Levenberg-Marquardt refinement. Beyond the paper; also the initialiser of the others."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.objects import ObjectModel
from oovpipe.pose.base import Estimate


@dataclass(frozen=True)
class PnPConfig:
    min_confidence: float = 0.25   # peak value a point needs to take part
    ransac_px: float = 2.5         # inlier threshold, heatmap px (converted to frame px per frame)
    min_inliers: int = 4


def pose_from_heatmaps(heat: Heatmaps, camera: Camera, obj: ObjectModel, cfg: PnPConfig = PnPConfig(),
                       guess: Pose | None = None) -> tuple[Pose | None, dict]:
    """PnP on the confident peaks; returns (pose or None, extras with peaks, confidence, inliers)."""
    peaks, conf = heat.peaks()
    ok = conf >= cfg.min_confidence
    extras = {"peaks": peaks, "confidence": conf, "used": ok}
    if ok.sum() < cfg.min_inliers:
        return None, extras
    frame_px_per_heat_px = 1.0 / (heat.s * abs(heat.A[0, 0]) * heat.M / heat.N)
    pts3, pts2 = obj.keypoints[ok].astype(np.float64), peaks[ok].astype(np.float64)
    K, D = camera.K, None
    use_guess = guess is not None
    rvec0 = cv2.Rodrigues(guess.R)[0] if use_guess else None
    tvec0 = guess.t.reshape(3, 1).copy() if use_guess else None
    found, rvec, tvec, inl = cv2.solvePnPRansac(
        pts3, pts2, K, D, rvec=rvec0, tvec=tvec0, useExtrinsicGuess=use_guess, iterationsCount=100,
        reprojectionError=cfg.ransac_px * frame_px_per_heat_px, confidence=0.999,
        flags=cv2.SOLVEPNP_ITERATIVE if use_guess else cv2.SOLVEPNP_SQPNP)
    if not found or inl is None or len(inl) < cfg.min_inliers:
        return None, extras
    inl = inl.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(pts3[inl], pts2[inl], K, D, rvec, tvec)
    pose = Pose.from_rotvec(rvec.ravel(), tvec.ravel())
    if (pose.apply(obj.keypoints)[:, 2] <= 0).any() or not np.isfinite(pose.t).all():
        return None, extras
    extras["inliers"] = np.flatnonzero(ok)[inl]
    return pose, extras


class PnPFromPeaks:
    reads_support = False

    def __init__(self, cfg: PnPConfig = PnPConfig()):
        self.cfg = cfg

    def reset(self, camera: Camera, obj: ObjectModel, init: Pose | None) -> None:
        self.camera, self.obj, self.last = camera, obj, init

    def __call__(self, frame: Frame, heat: Heatmaps) -> Estimate:
        pose, extras = pose_from_heatmaps(heat, frame.camera, self.obj, self.cfg)
        if pose is None:
            return Estimate(None, 0.0, extras)
        self.last = pose
        return Estimate(pose, float(extras["confidence"][extras["inliers"]].mean()), extras)
