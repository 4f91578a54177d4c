"""Synthetic renders: the z-buffer pass of ``oovpipe.raster``, then Lambertian shading with a
random light and tint, sensor noise and blur, over a background photograph."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, in_image, project, visible_fraction
from oovpipe.objects import Mesh, ObjectModel
from oovpipe.raster import rasterise, texels
from oovpipe.synth import backgrounds


@dataclass(frozen=True)
class RenderConfig:
    """Randomisation ranges. ``pool``: background pool, ``train`` or ``test``."""

    pool: str = "train"
    ambient: tuple[float, float] = (0.25, 0.6)
    diffuse: tuple[float, float] = (0.4, 0.9)
    tint: float = 0.15          # per-render random colour change of each part, fraction
    noise_std: tuple[float, float] = (0.0, 6.0)
    blur_prob: float = 0.5
    blur_sigma: tuple[float, float] = (0.3, 1.2)


@dataclass(frozen=True)
class RenderResult:
    """``image``: [H x W x 3] uint8 RGB; ``mask``: [H x W] bool object pixels;
    ``keypoints``: [n x 2] frame px (also those outside); ``in_image``: [n] bool."""

    image: np.ndarray
    mask: np.ndarray
    keypoints: np.ndarray
    in_image: np.ndarray
    visible_fraction: float
    pose: Pose


def shade(mesh: Mesh, pose: Pose, face: np.ndarray, uv: np.ndarray, background: np.ndarray,
          rng: np.random.Generator, cfg: RenderConfig) -> np.ndarray:
    """Flat Lambertian shading with a random light, textures, noise and blur, over ``background``."""
    img = background.astype(np.float32)
    mask = face >= 0
    if mask.any():
        tri = mesh.vertices[mesh.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) @ pose.R.T
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
        light = np.array([rng.uniform(-1, 1), rng.uniform(-1, 0.3), -1.0])  # roughly from the camera side
        light /= np.linalg.norm(light)
        lambert = rng.uniform(*cfg.ambient) + rng.uniform(*cfg.diffuse) * np.clip(-n @ light, 0, None)
        tint = 1 + rng.uniform(-cfg.tint, cfg.tint, (1, 3))
        face_rgb = mesh.colors.astype(np.float32) * tint * lambert[:, None]      # [F x 3]
        img[mask] = face_rgb[face[mask]] * texels(mesh, face, uv)
    if rng.random() < cfg.blur_prob:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(*cfg.blur_sigma))
    std = rng.uniform(*cfg.noise_std)
    if std > 0:
        img += rng.standard_normal(img.shape, dtype=np.float32) * std
    return np.clip(img, 0, 255).astype(np.uint8)


def render(obj: ObjectModel, camera: Camera, pose: Pose, rng: np.random.Generator,
           cfg: RenderConfig = RenderConfig(), background: np.ndarray | None = None) -> RenderResult:
    """Render ``obj`` seen by ``camera`` at ``pose`` (T_cam_obj) over a background from ``cfg.pool``."""
    if background is None:
        background = backgrounds.sample(rng, cfg.pool, camera.width, camera.height)
    face, uv, _ = rasterise(obj.mesh, camera, pose)
    image = shade(obj.mesh, pose, face, uv, background, rng, cfg)
    kp = project(camera, pose, obj.keypoints)
    return RenderResult(image, face >= 0, kp, in_image(kp, camera.width, camera.height),
                        visible_fraction(kp, camera.width, camera.height), pose)
