"""Backgrounds from two disjoint pools, ``train`` and ``test``: procedural textures and the
real photographs that scikit-image bundles. No image is in both pools."""

from __future__ import annotations

from functools import cache

import cv2
import numpy as np

# scikit-image sample images that ship inside the wheel (no download). ``cat`` is left out: it
# is the same photograph as ``chelsea``.
PHOTOS = {
    "train": ("astronaut", "brick", "camera", "coffee", "coins", "grass", "hubble_deep_field",
              "immunohistochemistry", "moon", "rocket", "page"),
    "test": ("chelsea", "clock", "gravel", "horse", "retina", "text", "colorwheel", "cell",
             "shepp_logan_phantom"),
}
PROCEDURAL_SEEDS = {"train": range(0, 24), "test": range(1000, 1012)}


def _to_rgb(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.dtype == bool:
        img = img.astype(np.float32)
    if img.dtype != np.uint8:
        img = (255 * (img - img.min()) / max(float(img.max() - img.min()), 1e-9)).astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return np.ascontiguousarray(img[..., :3])


def procedural(seed: int, size: int = 512) -> np.ndarray:
    """A seeded procedural background: smooth noise, stripes, checks or blobs, coloured."""
    rng = np.random.default_rng(seed)
    kind = seed % 4
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    if kind == 0:
        g = sum(cv2.resize(rng.random((k, k)).astype(np.float32), (size, size), interpolation=cv2.INTER_CUBIC) / i
                for i, k in enumerate((4, 16, 64), start=1))
    elif kind == 1:
        a = rng.uniform(0, np.pi)
        g = np.sin((x * np.cos(a) + y * np.sin(a)) * rng.uniform(10, 60))
    elif kind == 2:
        n = rng.integers(4, 16)
        g = ((np.floor(x * n) + np.floor(y * n)) % 2).astype(np.float32)
    else:
        g = np.zeros((size, size), np.float32)
        for _ in range(30):
            cx, cy, r = rng.random(), rng.random(), rng.uniform(0.02, 0.15)
            g += np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / r**2) * rng.uniform(-1, 1)
    g = (g - g.min()) / max(float(g.max() - g.min()), 1e-9)
    c0, c1 = rng.uniform(0, 255, 3), rng.uniform(0, 255, 3)
    return (c0 + g[..., None] * (c1 - c0)).astype(np.uint8)


@cache
def pool(name: str) -> tuple[np.ndarray, ...]:
    """All images of pool ``train`` or ``test``, RGB uint8."""
    import skimage.data

    photos = []
    for p in PHOTOS[name]:
        img = getattr(skimage.data, p)()
        photos.append(_to_rgb(img))
    return tuple(photos) + tuple(procedural(s) for s in PROCEDURAL_SEEDS[name])


def sample(rng: np.random.Generator, pool_name: str, width: int, height: int) -> np.ndarray:
    """A random crop of a random pool image, resized, flipped and colour-shifted: [H x W x 3] uint8."""
    images = pool(pool_name)
    img = images[rng.integers(len(images))]
    h, w = img.shape[:2]
    frac = rng.uniform(0.3, 1.0)
    cw = max(8, int(w * frac))
    ch = max(8, min(h, int(cw * height / width)))
    x0, y0 = rng.integers(0, w - cw + 1), rng.integers(0, h - ch + 1)
    crop = cv2.resize(img[y0:y0 + ch, x0:x0 + cw], (width, height), interpolation=cv2.INTER_LINEAR)
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    gain = rng.uniform(0.6, 1.3, 3)
    return np.clip(crop * gain + rng.uniform(-30, 30), 0, 255).astype(np.uint8)
