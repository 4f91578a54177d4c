"""``optimise``: the paper's second tracker. Cost images C_i = -log of the normalised, smoothed
heatmaps; Phi(R, t) = sum_i C_i(p^s_i) minimised from the previous pose (first frame: PnP from
peaks) with L-BFGS on analytic gradients (cost-image gradients times the projection Jacobian),
coarse to fine: heavy smoothing first for long-range support, then less."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose, project
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.objects import ObjectModel
from oovpipe.pose.base import Estimate
from oovpipe.pose.pnp import PnPConfig, pose_from_heatmaps


@dataclass(frozen=True)
class OptimiserConfig:
    blur_sigmas: tuple[float, ...] = (8.0, 3.0, 0.0)   # heatmap px at M = 128: coarse to fine, first frame
    track_sigmas: tuple[float, ...] = (1.0,)           # from the previous frame's pose
    iterations: int = 8
    eps: float = 1e-6
    lost_score: float = 0.05
    lost_frames: int = 5


def cost_images(maps: np.ndarray, sigma: float, eps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """[n x M x M] heatmaps -> cost images and their x / y gradients, each [n x M x M]."""
    m = maps.astype(np.float32)
    if sigma > 0:  # OpenCV blurs all maps in one call as the channels of one image
        m = cv2.GaussianBlur(np.ascontiguousarray(m.transpose(1, 2, 0)), (0, 0), sigma).reshape(m.shape[1], m.shape[2], -1)
        m = m.transpose(2, 0, 1)
    m = m / np.maximum(m.sum((1, 2), keepdims=True), 1e-12)
    C = -np.log(m + eps)
    gy, gx = np.gradient(C, axis=(1, 2))
    return C, gx, gy


class PoseCost:
    """Phi and its gradient in 6 parameters around ``pose``: a rotation vector (rad) about the
    object centre, in camera axes, and a translation in object diameters."""

    def __init__(self, heat: Heatmaps, camera: Camera, obj: ObjectModel, sigma: float, eps: float):
        self.heat, self.K, self.obj = heat, camera.K, obj
        C, gx, gy = cost_images(heat.maps, sigma, eps)
        self.cmax = C.max(axis=(1, 2))
        # cost minus its maximum, so that off the map it reads 0, i.e. the map's highest cost
        self.stack = np.stack([C - self.cmax[:, None, None], gx, gy])
        self.G = heat.s * heat.M / heat.N * heat.A[:, :2]  # d(heatmap px) / d(frame px)

    def pose_at(self, base: Pose, x: np.ndarray) -> Pose:
        c, d = self.obj.centre, self.obj.diameter
        dR = Rotation.from_rotvec(x[:3]).as_matrix()
        R = dR @ base.R
        t = base.R @ c + base.t - R @ c + d * x[3:]
        return Pose(R, t)

    def __call__(self, base: Pose, x: np.ndarray) -> tuple[float, np.ndarray]:
        pose = self.pose_at(base, x)
        X = pose.apply(self.obj.keypoints)                       # [n x 3] camera frame
        Z = np.maximum(X[:, 2], 1e-6)
        uv = X[:, :2] / Z[:, None] * self.K[[0, 1], [0, 1]] + self.K[:2, 2]
        c0, gx, gy = self.heat.sample(uv[None], self.stack)[:, 0]
        cost = c0 + self.cmax
        gh = np.stack([gx, gy], 1)
        gp = gh @ self.G                                          # dC / d(frame px)   [n x 2]
        fx, fy = self.K[0, 0], self.K[1, 1]
        gX = np.stack([gp[:, 0] * fx / Z, gp[:, 1] * fy / Z,
                       -(gp[:, 0] * fx * X[:, 0] + gp[:, 1] * fy * X[:, 1]) / Z**2], 1)   # dC / dX  [n x 3]
        v = (self.obj.keypoints - self.obj.centre) @ pose.R.T    # R (X_obj - c): the lever of the rotation
        g_rot = np.cross(v, gX).sum(0)
        g_t = gX.sum(0) * self.obj.diameter
        return float(cost.sum()), np.concatenate([g_rot, g_t])


def refine(heat: Heatmaps, camera: Camera, obj: ObjectModel, init: Pose, cfg: OptimiserConfig,
           sigmas: tuple[float, ...] | None = None) -> tuple[Pose, float]:
    """Coarse-to-fine minimisation of Phi from ``init``; returns the pose and the final cost."""
    pose, cost = init, np.inf
    for sigma in sigmas or cfg.blur_sigmas:
        f = PoseCost(heat, camera, obj, sigma * heat.M / 128, cfg.eps)
        res = minimize(lambda x, base=pose: f(base, x), np.zeros(6), jac=True, method="L-BFGS-B",
                       options={"maxiter": cfg.iterations})
        pose, cost = f.pose_at(pose, res.x), float(res.fun)
    return pose, cost


class Optimiser:
    def __init__(self, cfg: OptimiserConfig = OptimiserConfig()):
        self.cfg = cfg

    def reset(self, camera: Camera, obj: ObjectModel, init: Pose | None) -> None:
        self.camera, self.obj, self.last, self.weak = camera, obj, init, 0

    def __call__(self, frame: Frame, heat: Heatmaps) -> Estimate:
        reinit = False
        if self.last is None:
            self.last, _ = pose_from_heatmaps(heat, frame.camera, self.obj, PnPConfig())
            if self.last is None:
                return Estimate(None, 0.0, {"reinit": False})
            reinit = True
        pose, cost = refine(heat, frame.camera, self.obj, self.last, self.cfg,
                            self.cfg.blur_sigmas if reinit else self.cfg.track_sigmas)
        score = float(heat.sample(project(frame.camera, pose, self.obj.keypoints)[None])[0].mean())
        extras = {"cost": cost, "reinit": reinit}
        self.weak = self.weak + 1 if score < self.cfg.lost_score else 0
        if self.weak >= self.cfg.lost_frames:
            extras["lost"] = True
            self.weak = 0
            again, _ = pose_from_heatmaps(heat, frame.camera, self.obj, PnPConfig())
            pose = again or pose
        self.last = pose
        return Estimate(pose, score, extras)
