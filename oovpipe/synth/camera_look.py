"""What a real camera does to a picture, randomised per training sample: a gray sensor, exposure
and gamma, vignetting, brightness-dependent noise, motion and defocus blur, JPEG, a glare on the
object and an occluder (a hand-like blob) over the object's edge. Works on float32 RGB in 0..255."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class LookConfig:
    """Share of samples each effect applies to, and its range."""

    gray: float = 0.5                         # converted to gray and back (a monochrome sensor)
    exposure: tuple[float, float] = (0.6, 1.8)   # gain before clipping (over-exposed paper included)
    gamma: tuple[float, float] = (0.7, 1.4)
    vignette: float = 0.5
    vignette_strength: tuple[float, float] = (0.1, 0.5)   # brightness lost in the corners
    shot_noise: tuple[float, float] = (0.0, 1.2)  # std = sqrt(k * brightness) (+ read noise)
    read_noise: tuple[float, float] = (0.0, 4.0)
    motion_blur: float = 0.25
    motion_px: tuple[float, float] = (2.0, 7.0)
    defocus: float = 0.25
    defocus_px: tuple[float, float] = (1.0, 3.0)
    jpeg: float = 0.5
    jpeg_quality: tuple[int, int] = (30, 95)
    glare: float = 0.3
    occluder: float = 0.3


def _disc(radius: float) -> np.ndarray:
    r = int(np.ceil(radius))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    k = (x**2 + y**2 <= radius**2 + 0.5).astype(np.float32)
    return k / k.sum()


def _line(length: float, angle: float) -> np.ndarray:
    n = int(np.ceil(length)) | 1
    k = np.zeros((n, n), np.float32)
    c = n // 2
    d = np.array([np.cos(angle), np.sin(angle)]) * (length - 1) / 2
    cv2.line(k, (int(round(c - d[0])), int(round(c - d[1]))), (int(round(c + d[0])), int(round(c + d[1]))), 1.0, 1)
    return k / max(k.sum(), 1e-6)


def occluder_mask(alpha: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
    """A hand-like blob (a palm and four fingers) centred on a point of the object's outline: [H x W] float32 0..1."""
    edge = cv2.Canny((alpha > 0.5).astype(np.uint8) * 255, 50, 150)
    ys, xs = np.nonzero(edge)
    if len(xs) == 0:
        return None
    H, W = alpha.shape
    k = rng.integers(len(xs))
    c = np.array([xs[k], ys[k]], float)
    size = rng.uniform(0.08, 0.25) * min(H, W)
    ang = rng.uniform(0, 2 * np.pi)
    m = np.zeros((H, W), np.uint8)
    cv2.ellipse(m, (int(c[0]), int(c[1])), (int(size * 0.6), int(size * 0.45)), np.degrees(ang), 0, 360, 255, -1)
    d = np.array([np.cos(ang), np.sin(ang)])
    n = np.array([-d[1], d[0]])
    for f in range(4):
        base = c + d * size * 0.4 + n * size * (f - 1.5) * 0.28
        tip = base + d * size * rng.uniform(0.6, 1.0)
        cv2.line(m, tuple(int(v) for v in base), tuple(int(v) for v in tip), 255, max(1, int(size * 0.2)))
    return cv2.GaussianBlur(m.astype(np.float32) / 255, (0, 0), 0.8)


def apply_look(img: np.ndarray, alpha: np.ndarray, rng: np.random.Generator, cfg: LookConfig = LookConfig()) -> np.ndarray:
    """``img``: [H x W x 3] float32 0..255 (object composited over its background); ``alpha``:
    [H x W] float32 0..1, the object's pixels. Returns float32 0..255."""
    H, W = img.shape[:2]
    if rng.random() < cfg.glare and alpha.any():
        ys, xs = np.nonzero(alpha > 0.5)
        k = rng.integers(len(xs))
        y, x = np.mgrid[0:H, 0:W].astype(np.float32)
        r = rng.uniform(0.05, 0.3) * min(H, W)
        blob = np.exp(-((x - xs[k]) ** 2 + (y - ys[k]) ** 2) / (2 * r**2)) * alpha
        img = img + blob[..., None] * rng.uniform(60, 200)
    if rng.random() < cfg.occluder:
        m = occluder_mask(alpha, rng)
        if m is not None:
            tone = rng.uniform(0.3, 1.0) * np.array([210, 160, 130]) * rng.uniform(0.9, 1.1, 3)
            shade = tone * (0.8 + 0.4 * rng.random((1, 1, 1)))
            img = img * (1 - m[..., None]) + shade * m[..., None]
    img = img * rng.uniform(*cfg.exposure)
    if rng.random() < cfg.vignette:
        y, x = np.mgrid[0:H, 0:W].astype(np.float32)
        r2 = ((x - W / 2) ** 2 + (y - H / 2) ** 2) / ((W / 2) ** 2 + (H / 2) ** 2)
        img = img * (1 - rng.uniform(*cfg.vignette_strength) * r2)[..., None]
    img = np.clip(img, 0, 255)
    img = 255 * (img / 255) ** rng.uniform(*cfg.gamma)
    if rng.random() < cfg.gray:
        g = img @ np.array([0.299, 0.587, 0.114], np.float32)
        img = np.repeat(g[..., None], 3, axis=2)
    if rng.random() < cfg.motion_blur:
        img = cv2.filter2D(img, -1, _line(rng.uniform(*cfg.motion_px), rng.uniform(0, np.pi)))
    elif rng.random() < cfg.defocus:
        img = cv2.filter2D(img, -1, _disc(rng.uniform(*cfg.defocus_px)))
    k, read = rng.uniform(*cfg.shot_noise), rng.uniform(*cfg.read_noise)
    std = np.sqrt(k * np.maximum(img, 0) + read**2)
    noise = rng.standard_normal(img.shape[:2], dtype=np.float32)[..., None] if (img[..., 0] == img[..., 1]).all() \
        else rng.standard_normal(img.shape, dtype=np.float32)
    img = np.clip(img + noise * std, 0, 255)
    if rng.random() < cfg.jpeg:
        q = int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1))
        ok, buf = cv2.imencode(".jpg", img.astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, q])
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED).astype(np.float32)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
    return img.astype(np.float32)
