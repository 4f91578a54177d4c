"""Procedural textures for object parts, made once per process (seeded, deterministic)."""

from __future__ import annotations

from functools import cache

import cv2
import numpy as np

from oovpipe.objects import TEXTURES

TEX_SIZE = 256
PX_PER_M = 800.0  # texture density: 256 px cover 0.32 m


def _noise(rng: np.random.Generator, size: int, scale: int) -> np.ndarray:
    small = rng.random((max(2, size // scale), max(2, size // scale))).astype(np.float32)
    return cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)


@cache
def texture(name: str) -> np.ndarray:
    """[TEX_SIZE x TEX_SIZE x 3] float32 multipliers around 1 (RGB, tiles seamlessly enough)."""
    rng = np.random.default_rng(TEXTURES.index(name))
    s = TEX_SIZE
    y, x = np.mgrid[0:s, 0:s].astype(np.float32)
    if name == "wood":
        grain = np.sin((x + 12 * _noise(rng, s, 16)) * 0.35) * 0.5 + 0.5
        g = 0.8 + 0.35 * grain + 0.1 * _noise(rng, s, 4)
        return np.repeat(g[..., None], 3, axis=2)
    if name == "fabric":
        weave = 0.9 + 0.1 * ((x.astype(int) // 2 + y.astype(int) // 2) % 2)
        g = weave * (0.85 + 0.3 * _noise(rng, s, 2))
        return np.repeat(g[..., None], 3, axis=2)
    if name == "plastic":
        g = 0.95 + 0.1 * _noise(rng, s, 32)
        return np.repeat(g[..., None], 3, axis=2)
    if name == "screen":
        # a desktop: a gradient wallpaper with a few windows
        img = np.stack([0.6 + 0.6 * x / s, 0.8 + 0.4 * y / s, 1.2 - 0.4 * x / s], axis=2)
        for _ in range(6):
            x0, y0 = rng.integers(0, s - 60, 2)
            w, h = rng.integers(40, 120, 2)
            img[y0:y0 + h, x0:x0 + w] = rng.uniform(0.6, 2.5, 3)
            img[y0:y0 + 8, x0:x0 + w] = 0.4
        return img.astype(np.float32)
    if name == "keys":
        pitch = 0.019 * PX_PER_M  # 19 mm key pitch
        kx, ky = (x % pitch) / pitch, (y % pitch) / pitch
        key = (kx > 0.12) & (kx < 0.88) & (ky > 0.12) & (ky < 0.88)
        g = np.where(key, 0.25, 1.0).astype(np.float32)
        legend = (np.abs(kx - 0.5) < 0.08) & (np.abs(ky - 0.45) < 0.15)
        g[key & legend] = 0.9
        return np.repeat(g[..., None], 3, axis=2)
    return np.ones((s, s, 3), np.float32)


@cache
def texture_stack() -> np.ndarray:
    """All textures as [T x S x S x 3], indexed like ``TEXTURES``."""
    return np.stack([texture(n) for n in TEXTURES])
