"""``pnp``: sub-pixel heatmap peaks (including predicted out-of-view points) -> RANSAC PnP ->
Levenberg-Marquardt refinement (``pose/solvers.py``). Beyond the paper; also the initialiser of
the others. For an object with a symmetry the pairs' peaks are tried either way and the pixels
pick the twin (``pose/symmetry.py``); a printed target's pose is polished on its corners
(``pose/target.py``)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from oovpipe.estimate import Diagnostics, Estimate, PeakFit
from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.objects import ObjectModel
from oovpipe.pose.solvers import solve_pnp_ransac
from oovpipe.pose.symmetry import nearer, pose_from_pairs, resolve_twin, symmetrized
from oovpipe.pose.target import corner_polish


@dataclass(frozen=True)
class PnPConfig:
    min_confidence: float = 0.25   # peak value a point needs to take part
    ransac_px: float = 2.5         # inlier threshold, heatmap px (converted to frame px per frame)
    min_inliers: int = 4
    ambiguous_px: float = 0.5      # planar: IPPE's two poses whose RMS reprojection errors differ by
                                   # less than this (heatmap px) are a tie, broken by the previous pose
    ransac_iterations: int = 200   # planar RANSAC: at most this many 4-point samples


def pose_from_heatmaps(heat: Heatmaps, camera: Camera, obj: ObjectModel, cfg: PnPConfig = PnPConfig(),
                       guess: Pose | None = None, prefer: Pose | None = None, image: np.ndarray | None = None,
                       image_affine: np.ndarray | None = None) -> tuple[Pose | None, PeakFit]:
    """PnP on the confident peaks; returns (pose or None, the fit: peaks, confidence, inliers and,
    with an ``image`` of a target, the corners the pose rests on).
    ``guess`` and ``prefer``: see ``solve_pnp_ransac``. For an object with a symmetry, ``image``
    (``camera``'s, or its crop by ``image_affine``) tells the pose from its twin, else ``prefer``."""
    heat = symmetrized(heat, obj)
    peaks, conf = heat.peaks()
    ok = conf >= cfg.min_confidence
    fit = PeakFit(peaks, conf, ok)
    if ok.sum() < cfg.min_inliers:
        return None, fit
    frame_px_per_heat_px = 1.0 / (heat.s * abs(heat.A[0, 0]) * heat.M / heat.N)
    if obj.symmetry is not None:
        # a keypoint's peak may be its twin's: the pairs' peaks either way, then the twin by the image
        memo: dict = {}   # the ways share most of their RANSAC samples

        def solve(p3, p2):
            found = solve_pnp_ransac(p3, p2, camera.K, cfg.ransac_px * frame_px_per_heat_px, front=obj.keypoints,
                                     min_inliers=cfg.min_inliers, tie_px=cfg.ambiguous_px * frame_px_per_heat_px,
                                     iterations=50, memo=memo)
            return None if found is None else found[0]

        pose = pose_from_pairs(heat, camera, obj, cfg.min_confidence, solve)
        corners = 0
        if pose is not None and image is not None:
            # the pixels tell the twins apart only at a precise pose: a target's corners give one first
            polished, corners = corner_polish(image, camera, obj, pose, image_affine)
            pose = resolve_twin(image, camera, obj, pose, image_affine) if polished is pose else polished
        elif pose is not None and prefer is not None:
            pose = nearer(pose, obj, prefer)
        return pose, replace(fit, inliers=np.flatnonzero(ok), corners=corners)
    found = solve_pnp_ransac(obj.keypoints[ok], peaks[ok], camera.K, cfg.ransac_px * frame_px_per_heat_px,
                             guess=guess, prefer=prefer, front=obj.keypoints, min_inliers=cfg.min_inliers,
                             tie_px=cfg.ambiguous_px * frame_px_per_heat_px, iterations=cfg.ransac_iterations)
    if found is None:
        return None, fit
    pose, inl = found
    corners = 0
    if image is not None and obj.target_corners is not None:
        pose, corners = corner_polish(image, camera, obj, pose, image_affine)
    return pose, replace(fit, inliers=np.flatnonzero(ok)[inl], corners=corners)


class PnPFromPeaks:
    reads_support = False

    def __init__(self, cfg: PnPConfig = PnPConfig()):
        self.cfg = cfg

    def reset(self, camera: Camera, obj: ObjectModel, init: Pose | None) -> None:
        self.camera, self.obj, self.last = camera, obj, init

    def __call__(self, frame: Frame, heat: Heatmaps) -> Estimate:
        # the previous pose only breaks a planar target's tie between IPPE's two poses
        pose, fit = pose_from_heatmaps(heat, frame.camera, self.obj, self.cfg, prefer=self.last)
        if pose is None:
            return Estimate(None, 0.0, Diagnostics(peaks=fit))
        self.last = pose
        return Estimate(pose, float(fit.confidence[fit.inliers].mean()), Diagnostics(peaks=fit))

    def redetect(self, frame: Frame, heat: Heatmaps, previous: Estimate) -> Estimate | None:
        """None: every frame is a detection from its own peaks already."""
        return None
