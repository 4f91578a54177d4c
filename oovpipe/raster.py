"""The z-buffer renderer that pose steps, synthesis and the texture baker share: a mesh rasterised
in numpy (faces, perspective-correct UVs, depth), and its surface colours (procedural textures,
mip-mapped pictures) in flat light.

No GPU or OpenGL: each triangle is rasterised over its bounding box with vectorised edge
functions, so the cost is a few numpy calls per visible triangle.
"""

from __future__ import annotations

import numpy as np

from oovpipe.geometry import Camera, Pose
from oovpipe.objects.model import Mesh
from oovpipe.objects.textures import TEX_SIZE, texture_density, texture_stack

NEAR = 0.02  # metres; triangles are clipped against this plane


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


def rasterise(mesh: Mesh, camera: Camera, pose: Pose, with_uv: bool = True) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Z-buffer pass. Returns ``face`` [H x W] int32 (-1: background), ``uv`` [H x W x 2] float32
    (metres on the face; None with ``with_uv=False``, for callers that need only faces and depth, at
    about half the cost) and ``depth`` [H x W] float32 (inf: background)."""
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
    uvbuf = np.zeros((H, W, 2), np.float32) if with_uv else None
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
            if not with_uv:
                continue
            u = (b0 * (uv[0, 0] / z[0]) + b1 * (uv[1, 0] / z[1]) + b2 * (uv[2, 0] / z[2])) / iz
            w = (b0 * (uv[0, 1] / z[0]) + b1 * (uv[1, 1] / z[1]) + b2 * (uv[2, 1] / z[2])) / iz
            uvr = uvbuf[y0:y1 + 1, x0:x1 + 1]
            uvr[win, 0] = u[win]
            uvr[win, 1] = w[win]
    return face, uvbuf, depth


def texels(mesh: Mesh, face: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The surface's colour multipliers at the object's pixels (``face >= 0``, in row-major order):
    [k x 3] float32, from each face's procedural texture or, where it has one, its picture."""
    mask = face >= 0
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
    return tex


def flat(mesh: Mesh, face: np.ndarray, uv: np.ndarray, background: np.ndarray) -> np.ndarray:
    """The object's colours in flat light (no shading, noise or blur) over ``background``
    [H x W x 3] uint8: [H x W x 3] uint8 RGB."""
    img = background.astype(np.float32)
    mask = face >= 0
    if mask.any():
        img[mask] = mesh.colors.astype(np.float32)[face[mask]] * texels(mesh, face, uv)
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


def bilinear_rgb(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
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
        sa = bilinear_rgb(a, u * a.shape[1] - 0.5, v * a.shape[0] - 0.5)
        b = pyramid[min(L + 1, len(pyramid) - 1)]
        sb = bilinear_rgb(b, u * b.shape[1] - 0.5, v * b.shape[0] - 0.5)
        out[sel] = sa * (1 - frac[sel]) + sb * frac[sel]
    outside = (uv[:, 0] < 0) | (uv[:, 0] > 1) | (uv[:, 1] < 0) | (uv[:, 1] > 1)
    out[outside] = 1.0
    return out
