"""A small z-buffer rasteriser in numpy: flat Lambertian shading, per-part colour and
procedural texture (perspective-correct UVs), random light, sensor noise and blur.

No GPU or OpenGL: each triangle is rasterised over its bounding box with vectorised edge
functions, so the cost is a few numpy calls per visible triangle plus one shading pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, in_image, project, visible_fraction
from oovpipe.objects import Mesh, ObjectModel
from oovpipe.synth import backgrounds
from oovpipe.synth.textures import TEX_SIZE, texture_density, texture_stack

NEAR = 0.02  # metres; triangles are clipped against this plane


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


def _clip_near(v: np.ndarray, uv: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Sutherland-Hodgman clip of one triangle (camera coords [3 x 3], uv [3 x 2]) to z >= NEAR;
    returns a triangle fan."""
    out_v, out_uv = [], []
    for i in range(3):
        a, b, ua, ub = v[i], v[(i + 1) % 3], uv[i], uv[(i + 1) % 3]
        if a[2] >= NEAR:
            out_v.append(a)
            out_uv.append(ua)
        if (a[2] >= NEAR) != (b[2] >= NEAR):
            f = (NEAR - a[2]) / (b[2] - a[2])
            out_v.append(a + f * (b - a))
            out_uv.append(ua + f * (ub - ua))
    return [(np.array([out_v[0], out_v[k], out_v[k + 1]]), np.array([out_uv[0], out_uv[k], out_uv[k + 1]]))
            for k in range(1, len(out_v) - 1)]


def rasterise(mesh: Mesh, camera: Camera, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Z-buffer pass. Returns ``face`` [H x W] int32 (-1: background), ``uv`` [H x W x 2] float32
    (metres on the face) and ``depth`` [H x W] float32 (inf: background)."""
    H, W = camera.height, camera.width
    K = camera.K
    vc = pose.apply(mesh.vertices)
    tri = vc[mesh.faces]                                     # [F x 3 x 3]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    front = np.einsum("fi,fi->f", normal, tri[:, 0]) < 0      # faces turned towards the camera
    zmin, zmax = tri[..., 2].min(1), tri[..., 2].max(1)
    candidates = np.nonzero(front & (zmax > NEAR))[0]

    depth = np.full((H, W), np.inf, np.float32)
    face = np.full((H, W), -1, np.int32)
    uvbuf = np.zeros((H, W, 2), np.float32)
    for f in candidates:
        pieces = [(tri[f], mesh.uv[f])] if zmin[f] >= NEAR else _clip_near(tri[f], mesh.uv[f])
        for v, uv in pieces:
            z = v[:, 2]
            p = v[:, :2] / z[:, None] * K[[0, 1], [0, 1]] + K[:2, 2]
            x0, y0 = np.maximum(np.ceil(p.min(0)).astype(int), 0)
            x1, y1 = np.minimum(np.floor(p.max(0)).astype(int), [W - 1, H - 1])
            if x0 > x1 or y0 > y1:
                continue
            area = (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0])
            if abs(area) < 1e-9:
                continue
            xs = np.arange(x0, x1 + 1, dtype=np.float32)[None, :]
            ys = np.arange(y0, y1 + 1, dtype=np.float32)[:, None]
            b0 = ((p[2, 0] - p[1, 0]) * (ys - p[1, 1]) - (p[2, 1] - p[1, 1]) * (xs - p[1, 0])) / area
            b1 = ((p[0, 0] - p[2, 0]) * (ys - p[2, 1]) - (p[0, 1] - p[2, 1]) * (xs - p[2, 0])) / area
            b2 = 1.0 - b0 - b1
            inside = (b0 >= 0) & (b1 >= 0) & (b2 >= 0)
            if not inside.any():
                continue
            iz = b0 / z[0] + b1 / z[1] + b2 / z[2]
            d = 1.0 / np.maximum(iz, 1e-9)
            region = depth[y0:y1 + 1, x0:x1 + 1]
            win = inside & (d < region)
            region[win] = d[win]
            face[y0:y1 + 1, x0:x1 + 1][win] = f
            u = (b0 * (uv[0, 0] / z[0]) + b1 * (uv[1, 0] / z[1]) + b2 * (uv[2, 0] / z[2])) / iz
            w = (b0 * (uv[0, 1] / z[0]) + b1 * (uv[1, 1] / z[1]) + b2 * (uv[2, 1] / z[2])) / iz
            uvr = uvbuf[y0:y1 + 1, x0:x1 + 1]
            uvr[win, 0] = u[win]
            uvr[win, 1] = w[win]
    return face, uvbuf, depth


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
        f = face[mask]
        texel = (uv[mask] * texture_density()[mesh.texture[f], None]).astype(np.int64) % TEX_SIZE
        tex = texture_stack()[mesh.texture[f], texel[:, 1], texel[:, 0]]
        if mesh.pictures:
            pic = mesh.picture[f]
            if (pic >= 0).any():
                footprint = uv_footprint(face, uv)[mask]
                for k in np.unique(pic[pic >= 0]):
                    sel = pic == k
                    tex[sel] = sample_mip(mesh.pictures[k], uv[mask][sel], footprint[sel])
        img[mask] = face_rgb[f] * tex
    if rng.random() < cfg.blur_prob:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(*cfg.blur_sigma))
    std = rng.uniform(*cfg.noise_std)
    if std > 0:
        img += rng.standard_normal(img.shape, dtype=np.float32) * std
    return np.clip(img, 0, 255).astype(np.uint8)


def uv_footprint(face: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Per pixel, how far the UVs move to the next pixel (the longer of the x and y steps, taken
    within the same face, forward or backward): [H x W] float32, for choosing a mip level."""
    def step(axis: int) -> np.ndarray:
        d = np.diff(uv, axis=axis)
        same = np.diff(face, axis=axis) == 0
        d = np.where(same[..., None], d, np.nan)
        pad = [(0, 0)] * 3
        fwd, bwd = pad.copy(), pad.copy()
        fwd[axis], bwd[axis] = (0, 1), (1, 0)
        a, b = np.pad(d, fwd, constant_values=np.nan), np.pad(d, bwd, constant_values=np.nan)
        d = np.where(np.isnan(a), b, a)
        return np.nan_to_num(np.linalg.norm(d, axis=2), nan=0.0)
    return np.maximum(step(0), step(1)).astype(np.float32)


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of [H x W x 3] at pixel coordinates (clamped at the border): [n x 3]."""
    h, w = img.shape[:2]
    x, y = np.clip(x, 0, w - 1), np.clip(y, 0, h - 1)
    x0, y0 = np.minimum(x.astype(np.int64), w - 2 if w > 1 else 0), np.minimum(y.astype(np.int64), h - 2 if h > 1 else 0)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    return ((img[y0, x0] * (1 - fx) + img[y0, x1] * fx) * (1 - fy)
            + (img[y1, x0] * (1 - fx) + img[y1, x1] * fx) * fy)


def sample_mip(pyramid: tuple[np.ndarray, ...], uv: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Trilinear samples of a picture's mip ``pyramid`` at ``uv`` (0..1, v up; outside: 1, untextured)
    with a pixel's UV ``footprint``, so that a distant pattern averages instead of aliasing: [n x 3]."""
    h, w = pyramid[0].shape[:2]
    level = np.clip(np.log2(np.maximum(footprint * max(h, w), 1e-6)), 0, len(pyramid) - 1)
    lo = np.floor(level).astype(np.int64)
    frac = (level - lo)[:, None]
    out = np.empty((len(uv), 3), np.float32)
    for L in np.unique(lo):
        sel = lo == L
        u, v = uv[sel, 0], 1 - uv[sel, 1]
        a = pyramid[L]
        sa = _bilinear(a, u * a.shape[1] - 0.5, v * a.shape[0] - 0.5)
        b = pyramid[min(L + 1, len(pyramid) - 1)]
        sb = _bilinear(b, u * b.shape[1] - 0.5, v * b.shape[0] - 0.5)
        out[sel] = sa * (1 - frac[sel]) + sb * frac[sel]
    outside = (uv[:, 0] < 0) | (uv[:, 0] > 1) | (uv[:, 1] < 0) | (uv[:, 1] > 1)
    out[outside] = 1.0
    return out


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
