"""Training and test views as the paper made them: full views of the object, transformed by a
random rotation, translation and scaling and cropped to N x N, so that points leave the image.

Full views are rendered once into a cache (object over a transparent background, with a random
light), then each sample warps one with ``cv2.warpAffine`` and composites it over a background
from the requested pool. That is ~20x cheaper than rendering every sample.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, apply_affine, in_image, visible_fraction
from oovpipe.objects import ObjectModel
from oovpipe.raster import rasterise
from oovpipe.synth import backgrounds
from oovpipe.synth.camera_look import LookConfig, apply_look
from oovpipe.synth.render import RenderConfig, shade

FULL_SIZE = 320      # full views are rendered at FULL_SIZE x FULL_SIZE
FULL_HFOV = 50.0


@dataclass(frozen=True)
class FullView:
    """``rgb``: [S x S x 3] uint8, ``alpha``: [S x S] uint8, ``keypoints``: [n x 2] px; ``K``: the
    pinhole camera of these px where known (renders, calibrated photos), for ``random_rotation``."""

    rgb: np.ndarray
    alpha: np.ndarray
    keypoints: np.ndarray
    pose: Pose
    close: bool = False   # rendered from close range (most of the object out of view)
    K: np.ndarray | None = None


def full_view_camera() -> Camera:
    return Camera.from_fov(FULL_SIZE, FULL_SIZE, FULL_HFOV)


def random_viewpoint(obj: ObjectModel, rng: np.random.Generator, camera: Camera) -> Pose:
    """A camera on a sphere around the object, far enough that all of it is in view."""
    az = -np.pi / 2 + np.radians(rng.uniform(*obj.view_azimuth_deg))  # azimuth 0: in front (-y)
    el = np.radians(rng.uniform(*obj.view_elevation_deg))
    r = obj.diameter / 2 / np.tan(np.radians(FULL_HFOV) / 2) * rng.uniform(1.05, 1.3)
    eye = obj.centre + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    pose = Pose.look_at(eye, obj.centre + rng.normal(0, 0.03 * obj.diameter, 3))
    roll = np.radians(rng.normal(0, 5))
    Rz = np.array([[np.cos(roll), -np.sin(roll), 0], [np.sin(roll), np.cos(roll), 0], [0, 0, 1]])
    return Pose(Rz @ pose.R, Rz @ pose.t)


CLOSE_DISTANCE = (0.45, 1.0)   # object diameters between a close-up camera and the point it looks at
TURN_DEG = 30.0                # a sample's largest turn in the image by default (train --turn)


def close_viewpoint(obj: ObjectModel, rng: np.random.Generator, distance: tuple[float, float] = CLOSE_DISTANCE) -> Pose:
    """A camera ``distance`` (0.45-1.0 by default) object diameters from a point on the object, in
    the viewing envelope, with every keypoint in front of it: the strong perspective of a real
    close-up, which zooming into a distant view does not give."""
    c, d = obj.centre, obj.diameter
    for _ in range(100):
        target = c + rng.uniform(0.3, 0.8) * (obj.keypoints[rng.integers(len(obj.keypoints))] - c)
        az = -np.pi / 2 + np.radians(rng.uniform(*obj.view_azimuth_deg))
        el = np.radians(rng.uniform(*obj.view_elevation_deg))
        eye = target + rng.uniform(*distance) * d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        pose = Pose.look_at(eye, target + rng.normal(0, 0.05 * d, 3))
        if pose.apply(obj.keypoints)[:, 2].min() > 0.05 * d:
            return pose
    return pose


def render_full_views(obj: ObjectModel, count: int, seed: int, progress=None, close_fraction: float = 0.0,
                      close_distance: tuple[float, float] = CLOSE_DISTANCE) -> list[FullView]:
    """``count`` renders over black with their masks; ``close_fraction`` of them from close range
    (``close_distance``, see ``close_viewpoint``)."""
    rng = np.random.default_rng(seed)
    camera = full_view_camera()
    black = np.zeros((FULL_SIZE, FULL_SIZE, 3), np.uint8)
    cfg = RenderConfig(blur_prob=0.0, noise_std=(0.0, 0.0))
    views = []
    from oovpipe.geometry import project

    for i in range(count):
        close = i < round(close_fraction * count)
        pose = close_viewpoint(obj, rng, close_distance) if close else random_viewpoint(obj, rng, camera)
        face, uv, _ = rasterise(obj.mesh, camera, pose)
        rgb = shade(obj.mesh, pose, face, uv, black, rng, cfg)
        views.append(FullView(rgb, (face >= 0).astype(np.uint8) * 255, project(camera, pose, obj.keypoints), pose, close,
                              camera.K))
        if progress:
            progress(i)
    return views


@dataclass(frozen=True)
class View:
    """One N x N sample. ``A``: 2x3 affine full-view px -> input px (a 3x3 homography for a training
    view with a perspective warp, ``make_view``); ``keypoints``: [n x 2] input px."""

    image: np.ndarray
    keypoints: np.ndarray
    in_image: np.ndarray
    visible_fraction: float
    A: np.ndarray
    full_index: int


def sample_affine(full: FullView, N: int, rng: np.random.Generator, target_vis: float | None = None,
                  tries: int = 30, tol: float = 0.05, turn: float = TURN_DEG) -> tuple[np.ndarray, float]:
    """A random similarity (rotation +-``turn`` deg, zoom, shift) from full-view px to N x N input px.

    With ``target_vis`` (0.3..1), draws until the visible fraction is within ``tol`` of it
    (``tries`` draws at most; then the closest).
    """
    kp = full.keypoints
    if full.close:  # already a close-up: only a mild similarity around the image centre
        S = full.rgb.shape[0]
        centre = (S - 1) / 2 + rng.uniform(-0.05, 0.05, 2) * S
        A = cv2.getRotationMatrix2D((float(centre[0]), float(centre[1])), rng.uniform(-15, 15),
                                    rng.uniform(0.95, 1.25) * N / S)
        A[:, 2] += (N - 1) / 2 - centre
        return A, visible_fraction(apply_affine(A, kp), N, N)
    c = kp.mean(0)
    extent = max(np.ptp(kp[:, 0]), np.ptp(kp[:, 1]), 1.0)
    best = None
    for _ in range(tries):
        zoom = np.exp(rng.uniform(np.log(0.7), np.log(4.0)))
        scale = zoom * 0.8 * N / extent
        angle = rng.uniform(-turn, turn)
        shift = rng.uniform(-0.5, 0.5, 2) * extent * min(zoom, 2.0) * 0.5
        A = cv2.getRotationMatrix2D((float(c[0] + shift[0]), float(c[1] + shift[1])), angle, scale)
        A[:, 2] += (N - 1) / 2 - (c + shift)
        vis = visible_fraction(apply_affine(A, kp), N, N)
        if target_vis is None or abs(vis - target_vis) <= tol:
            return A, vis
        if best is None or abs(vis - target_vis) < abs(best[1] - target_vis):
            best = (A, vis)
    return best


def compose(full: FullView, A: np.ndarray, N: int, rng: np.random.Generator, pool: str,
            jitter: bool = True, look: LookConfig | None = None) -> np.ndarray:
    """Warp the full view by ``A`` (2x3 affine or 3x3 homography) and paste it over a background from
    ``pool``: [N x N x 3] uint8; with ``look`` (and ``jitter``), then what a real camera does to it
    (``camera_look``)."""
    warp = cv2.warpAffine if A.shape[0] == 2 else cv2.warpPerspective
    rgb = warp(full.rgb, A, (N, N), flags=cv2.INTER_LINEAR)
    alpha = warp(full.alpha, A, (N, N), flags=cv2.INTER_LINEAR).astype(np.float32)[..., None] / 255
    bg = backgrounds.sample(rng, pool, N, N).astype(np.float32)
    img = rgb.astype(np.float32)
    if jitter:
        img = img * rng.uniform(0.7, 1.3, 3) + rng.uniform(-20, 20)
    img = alpha * img + (1 - alpha) * bg
    if jitter and look is not None:
        return np.clip(apply_look(img, alpha[..., 0], rng, look), 0, 255).astype(np.uint8)
    if jitter and rng.random() < 0.4:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.0))
    if jitter:
        img += rng.standard_normal(img.shape, dtype=np.float32) * rng.uniform(0, 6)
    return np.clip(img, 0, 255).astype(np.uint8)


def make_view(full_views: list[FullView], index: int, N: int, rng: np.random.Generator, pool: str,
              target_vis: float | None = None, jitter: bool = True, tries: int = 30, tol: float = 0.05,
              look: LookConfig | None = None, perspective: float = 0.0, rotate: float = 0.0,
              turn: float = TURN_DEG) -> View:
    """A sample of full view ``index``; with ``rotate`` > 0 (degrees) first seen by its camera turned
    about its centre (``random_rotation``: exact for any object), with ``perspective`` > 0 then its
    plane warped by ``random_perspective`` (planar objects only: the labels stay exact on the plane)."""
    full = full_views[index]
    P = None
    if rotate > 0:
        if full.K is None:
            raise ValueError("rotate needs the full view's camera K (renders, or photos with their calibration)")
        P = random_rotation(full.K, full.keypoints, rng, rotate)
        full = replace(full, keypoints=apply_homography(P, full.keypoints))
    if perspective > 0:
        Q = random_perspective(full.keypoints, rng, perspective)
        full = replace(full, keypoints=apply_homography(Q, full.keypoints))
        P = Q if P is None else Q @ P
    A, vis = sample_affine(full, N, rng, target_vis, tries, tol, turn)
    kp = apply_affine(A, full.keypoints)
    H = A if P is None else np.vstack([A, [0.0, 0.0, 1.0]]) @ P
    return View(compose(full, H, N, rng, pool, jitter, look), kp, in_image(kp, N, N), vis, H, index)


def random_perspective(kp: np.ndarray, rng: np.random.Generator, strength: float) -> np.ndarray:
    """A 3x3 homography that moves each corner of the square around the keypoints by up to
    ``strength`` of its half side (as torchvision's RandomPerspective): for a plane, its view from
    another camera, so a planar object gets viewpoints its photos lack with exact labels."""
    c = (kp.min(0) + kp.max(0)) / 2
    half = max(float(np.ptp(kp, axis=0).max()), 1.0) / 2
    src = c + half * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    dst = src + rng.uniform(-strength, strength, (4, 2)) * half
    return cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32))


def random_rotation(K: np.ndarray, kp: np.ndarray, rng: np.random.Generator, max_deg: float) -> np.ndarray:
    """The 3x3 homography K R K^-1 of the camera turned about its centre by up to ``max_deg`` about a
    random axis: the same scene from the same point, so the labels stay exact for any object (no new
    face, but the object's perspective off the optical axis). Halved until every keypoint's ray stays
    within 70 deg of the turned axis."""
    K_inv = np.linalg.inv(K)
    rays = np.column_stack([kp, np.ones(len(kp))]) @ K_inv.T
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = np.radians(rng.uniform(0, max_deg))
    for _ in range(8):
        R = cv2.Rodrigues(axis * angle)[0]
        if (rays @ R.T)[:, 2].min() > np.cos(np.radians(70)):
            break
        angle /= 2
    else:
        R = np.eye(3)
    return K @ R @ K_inv


def apply_homography(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """[n x 2] points through the 3x3 homography ``H``."""
    return cv2.perspectiveTransform(np.asarray(pts, np.float64).reshape(-1, 1, 2), np.asarray(H, np.float64)).reshape(-1, 2)


def gaussian_heatmaps(points_hm: np.ndarray, M: int, sigma: float) -> np.ndarray:
    """[n x 2] heatmap px -> [n x M x M] float32 Gaussians (peak 1); a point whose centre is off
    the M x M canvas gets an empty map."""
    g = np.arange(M, dtype=np.float32)
    k = np.float32(-1 / (2 * sigma**2))
    ex = np.exp(k * (g[None, :] - points_hm[:, 0:1].astype(np.float32)) ** 2)   # [n x M]
    ey = np.exp(k * (g[None, :] - points_hm[:, 1:2].astype(np.float32)) ** 2)
    maps = ey[:, :, None] * ex[:, None, :]     # separable: 2 n M exponentials, not n M^2
    on = in_image(points_hm, M, M)
    maps[~on] = 0
    return maps.astype(np.float32)
