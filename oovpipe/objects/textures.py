"""Procedural textures for object parts, made once per process (seeded, deterministic)."""

from __future__ import annotations

from functools import cache

import cv2
import numpy as np

from oovpipe.objects import TEXTURES

TEX_SIZE = 256
PX_PER_M = 800.0  # texture density: 256 px cover 0.32 m
# textures that are a picture of one whole face rather than a tiling material: their density
KEYS_WIDTH_M = 0.44
DENSITY = {"keys": TEX_SIZE / KEYS_WIDTH_M}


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
        return _key_layout()
    return np.ones((s, s, 3), np.float32)


# A full-size keyboard, front row first: (width in key units, or a negative gap), per row; the
# navigation block and the numeric keypad follow the main block. Keys are 19 mm apart.
_ROWS = (
    ((1.25, 1.25, 1.25, 6.25, 1.25, 1.25, 1.25, 1.25), (-0.5, 1, 1, 1), (-0.5, 2, 1)),
    ((2.25, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 2.75), (-1.5, 1, -1), (-0.5, 1, 1, 1)),
    ((1.75, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 2.25), (-3.5,), (-0.5, 1, 1, 1)),
    ((1.5, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1.5), (-0.5, 1, 1, 1), (-0.5, 1, 1, 1)),
    ((1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 2), (-0.5, 1, 1, 1), (-0.5, 1, 1, 1, 1)),
    ((1, -1, 1, 1, 1, 1, -0.5, 1, 1, 1, 1, -0.5, 1, 1, 1, 1), (-0.5, 1, 1, 1), ()),
)


def _key_layout() -> np.ndarray:
    """The top face of a keyboard (u: left to right, v: front to back, ``DENSITY['keys']`` px/m):
    dark keys on a light body in a real layout, so that no two parts of it look alike: a wide
    space bar at the front left of centre, the keypad on the right, Esc and Enter lighter."""
    s = TEX_SIZE
    px = DENSITY["keys"] * 0.019                      # one key unit in texels
    g = np.ones((s, s), np.float32)
    y0 = 0.006 * DENSITY["keys"]                      # front margin
    for r, blocks in enumerate(_ROWS):
        x = 0.006 * DENSITY["keys"]
        for block in blocks:
            for w in block:
                if w < 0:
                    x += -w * px
                    continue
                shade = 0.25
                if (r == 5 and x < px) or (r == 2 and w == 2.25):
                    shade = 0.55                      # Esc, Enter
                cv2.rectangle(g, (int(x + 0.1 * px), int(y0 + r * px + 0.1 * px)),
                              (int(x + (w - 0.1) * px), int(y0 + (r + 0.9) * px)), shade, -1)
                x += w * px
    return np.repeat(g[..., None], 3, axis=2)


@cache
def texture_density() -> np.ndarray:
    """Texels per metre of every texture, indexed like ``TEXTURES``."""
    return np.array([DENSITY.get(n, PX_PER_M) for n in TEXTURES])


@cache
def texture_stack() -> np.ndarray:
    """All textures as [T x S x S x 3], indexed like ``TEXTURES``."""
    return np.stack([texture(n) for n in TEXTURES])
