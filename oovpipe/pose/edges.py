"""The pose polished on the image's edges (moving edges, as in RAPiD and ViSP's model-based
tracker): points sampled along the mesh's outline and creases at the pose are matched to the
strongest image edges along their normals, and Gauss-Newton steps on the point-to-edge distances
move the pose, robustly weighted (Tukey), the search narrowing each round. It needs a pose within
a few pixels, which the heatmaps give; the edges then give the last pixel, which they do not."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, rotation_deg
from oovpipe.objects import ObjectModel
from oovpipe.objects.model import Mesh
from oovpipe.raster import rasterise


@dataclass(frozen=True)
class EdgeConfig:
    """The search: ``search_px`` each side of a sampled point at the first round, halved each round
    down to 2 px; points every ``spacing_px`` along a projected edge; an image edge counts from
    ``min_gradient`` gray levels per px across it (a texture's weaker edges are none) and, where
    ``relative_gradient`` is set, from that share of what the searches find (for blurred images).
    The result stands on ``min_points`` samples within 2 px of an edge, a turn of at most
    ``max_turn_deg`` and a move of the object's centre of at most ``max_shift`` of its distance (the
    edges of a part in view hold the depth weakly); else the polish does not run. Every length is in
    px of the image scaled down until the object's part in view spans ``work_px`` (a close-up's
    edges are as wide as its blur: there they are sharp again). The filter's step also keeps its
    estimate where the heatmaps hold the polished pose less than ``keep_score`` times as well (edges
    fit a symmetric object turned as well as the right way)."""

    search_px: float = 10.0
    work_px: float = 200.0       # the search runs on the image scaled so the object spans at most this many px
    spacing_px: float = 5.0
    rounds: int = 4
    steps: int = 2               # Gauss-Newton steps per round
    min_gradient: float = 12.0
    relative_gradient: float = 0.0   # ... and from this share of the upper quartile of the strongest edge along each search
    crease_deg: float = 30.0     # mesh edges between faces this far apart count as creases
    min_points: int = 16
    max_turn_deg: float = 20.0
    max_shift: float = 0.1       # ... and a move of the object's centre of at most this share of its distance
    keep_score: float = 0.8


@dataclass(frozen=True)
class EdgeFit:
    """``used``: samples within 2 px of an image edge at the polished pose; ``sampled``: those searched."""

    pose: Pose
    used: int
    sampled: int


def mesh_edges(mesh: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every edge of the mesh once: [E x 2] vertices, [E x 2] the faces beside it (-1: none), and
    the angle in degrees between those faces' normals (180 for a boundary edge). Vertices at the
    same place are one (a textured mesh repeats them along its seams)."""
    _, first, same = np.unique(np.round(mesh.vertices, 7), axis=0, return_index=True, return_inverse=True)
    faces_at = first[same.reshape(-1)][mesh.faces]                  # each corner as the first vertex there
    tri = mesh.vertices[mesh.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    beside: dict[tuple[int, int], list[int]] = {}
    for f, (a, b, c) in enumerate(faces_at):
        for e in ((a, b), (b, c), (c, a)):
            beside.setdefault((min(e), max(e)), []).append(f)
    edges = np.array(list(beside), np.int64).reshape(-1, 2)
    faces = np.array([(fs + [-1])[:2] for fs in beside.values()], np.int64).reshape(-1, 2)
    two = faces[:, 1] >= 0
    angle = np.full(len(edges), 180.0)
    angle[two] = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n[faces[two, 0]], n[faces[two, 1]]), -1, 1)))
    return edges, faces, angle


def _samples(obj: ObjectModel, camera: Camera, pose: Pose, cfg: EdgeConfig, edges) -> tuple[np.ndarray, np.ndarray]:
    """3D points along the edges seen at ``pose`` (outline: one face beside it turned to the
    camera; crease: both, at ``crease_deg`` or more), not hidden by the mesh, and each one's edge
    direction in 3D: ([P x 3], [P x 3])."""
    mesh = obj.mesh
    ev, ef, angle = edges
    vc = pose.apply(mesh.vertices)
    tri = vc[mesh.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    front = np.einsum("fi,fi->f", normal, tri[:, 0]) < 0
    f0 = front[ef[:, 0]]
    f1 = np.where(ef[:, 1] >= 0, front[ef[:, 1]], False)
    seen = (f0 != f1) | (f0 & f1 & (angle >= cfg.crease_deg))
    a, b = mesh.vertices[ev[seen, 0]], mesh.vertices[ev[seen, 1]]
    za, zb = vc[ev[seen, 0], 2], vc[ev[seen, 1], 2]
    ok = (za > 1e-3) & (zb > 1e-3)
    a, b, za, zb = a[ok], b[ok], za[ok], zb[ok]
    if not len(a):
        return np.zeros((0, 3)), np.zeros((0, 3))
    f = camera.K[0, 0]
    length_px = f * np.linalg.norm(a - b, axis=1) / np.minimum(za, zb)
    counts = np.clip((length_px / cfg.spacing_px).astype(int), 2, 200)
    pts, dirs = [], []
    for ai, bi, k in zip(a, b, counts):
        s = (np.arange(k) + 0.5) / k
        pts.append(ai + s[:, None] * (bi - ai))
        dirs.append(np.repeat((bi - ai)[None], k, 0))
    pts, dirs = np.concatenate(pts), np.concatenate(dirs)
    return _unhidden(obj, camera, pose, pts, dirs)


def _unhidden(obj, camera, pose, pts, dirs):
    """The samples the mesh itself does not hide (depth test on a render at most 320 px wide)."""
    scale = min(1.0, 320.0 / max(camera.width, camera.height))
    K = camera.K.copy()
    K[:2] *= scale
    small = Camera(K, max(1, int(camera.width * scale)), max(1, int(camera.height * scale)))
    _, _, depth = rasterise(obj.mesh, small, pose, with_uv=False)
    pc = pose.apply(pts)
    uv = pc[:, :2] / pc[:, 2:3] * K[[0, 1], [0, 1]] + K[:2, 2]
    x = np.clip(np.round(uv[:, 0]).astype(int), 0, small.width - 1)
    y = np.clip(np.round(uv[:, 1]).astype(int), 0, small.height - 1)
    near = depth.copy()
    near[~np.isfinite(near)] = np.inf
    near = cv2.dilate(near, np.ones((3, 3), np.uint8))   # the farthest depth around: lenient at the outline
    tol = 0.02 * max(float(np.ptp(obj.mesh.vertices, axis=0).max()), 1e-6)
    keep = pc[:, 2] <= near[y, x] + tol
    return pts[keep], dirs[keep]


def _project(K, R, t, pts):
    pc = pts @ R.T + t
    z = pc[:, 2]
    uv = pc[:, :2] / z[:, None] * K[[0, 1], [0, 1]] + K[:2, 2]
    return uv, pc


def _normals(K, R, t, pts, dirs) -> tuple[np.ndarray, np.ndarray]:
    """The samples' projections [P x 2] and the image normals [P x 2] of their edges at (R, t)."""
    uv, _ = _project(K, R, t, pts)
    tip, _ = _project(K, R, t, pts + 1e-3 * dirs / (np.linalg.norm(dirs, axis=1, keepdims=True) + 1e-12))
    d = tip - uv
    return uv, np.stack([-d[:, 1], d[:, 0]], 1) / (np.linalg.norm(d, axis=1, keepdims=True) + 1e-12)


def _gradients(gray: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x and y gradients of a gray image blurred by 1 px, in gray levels per px."""
    g = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), 1.0)
    return cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3) / 8, cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3) / 8


def _search(gx, gy, uv, normal, reach: float, min_gradient: float, relative: float = 0.0) -> np.ndarray:
    """For each point, the offsets along its normal (px, up to 3, strongest first; NaN: none) of the
    local maxima of the image gradient across it within ``reach``, from ``min_gradient`` and from
    ``relative`` times the upper quartile of the lines' strongest gradients."""
    k = np.arange(-np.ceil(reach), np.ceil(reach) + 1, dtype=np.float32)
    xs = (uv[:, 0:1] + k[None] * normal[:, 0:1]).astype(np.float32)
    ys = (uv[:, 1:2] + k[None] * normal[:, 1:2]).astype(np.float32)
    g = np.abs(cv2.remap(gx, xs, ys, cv2.INTER_LINEAR) * normal[:, 0:1]
               + cv2.remap(gy, xs, ys, cv2.INTER_LINEAR) * normal[:, 1:2])
    floor = max(min_gradient, relative * float(np.percentile(g.max(1), 75))) if len(g) else min_gradient
    peak = np.zeros_like(g, bool)
    peak[:, 1:-1] = (g[:, 1:-1] >= g[:, :-2]) & (g[:, 1:-1] > g[:, 2:]) & (g[:, 1:-1] >= floor)
    score = np.where(peak, g, -1.0)
    order = np.argsort(-score, axis=1)[:, :3]
    best = np.take_along_axis(score, order, 1)
    # a peak's sub-pixel place: the parabola through it and its neighbours
    left = np.take_along_axis(g, np.clip(order - 1, 0, g.shape[1] - 1), 1)
    mid = np.take_along_axis(g, order, 1)
    right = np.take_along_axis(g, np.clip(order + 1, 0, g.shape[1] - 1), 1)
    denom = left - 2 * mid + right
    sub = np.where(np.abs(denom) > 1e-6, 0.5 * (left - right) / np.where(denom == 0, 1, denom), 0.0)
    off = k[order] + np.clip(sub, -0.5, 0.5)
    return np.where(best > 0, off, np.nan)


def pose_rows(p: np.ndarray, n: np.ndarray, fx: float, fy: float) -> np.ndarray:
    """The Gauss-Newton rows [P x 6] of residuals ``n . uv`` of camera points ``p`` [P x 3] (``n``
    [P x 2] per point, e.g. an edge's normal) in a turn about the camera and a move: d/d(omega, v)."""
    z = p[:, 2]
    du = np.stack([fx / z, np.zeros_like(z), -fx * p[:, 0] / z**2], 1)   # d(uv)/d(camera point)
    dv = np.stack([np.zeros_like(z), fy / z, -fy * p[:, 1] / z**2], 1)
    dn = n[:, 0:1] * du + n[:, 1:2] * dv
    return np.concatenate([np.cross(p, dn), dn], 1)


def moved_too_far(obj: ObjectModel, start: Pose, end: Pose, max_turn_deg: float, max_shift: float) -> bool:
    """Whether a polish from ``start`` to ``end`` turned the object by more than ``max_turn_deg`` or
    moved its centre by more than ``max_shift`` of its distance."""
    c0, c1 = start.apply(obj.centre[None])[0], end.apply(obj.centre[None])[0]
    return rotation_deg(end.R, start.R) > max_turn_deg or np.linalg.norm(c1 - c0) > max_shift * np.linalg.norm(c0)


def _working_scale(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose, work_px: float,
                   mask: np.ndarray | None = None):
    """``image``, ``camera`` (and ``mask``) scaled down so that the object's projection, clipped to
    the image, spans at most ``work_px`` (the same pose holds in both)."""
    pc = pose.apply(obj.mesh.vertices)
    if (pc[:, 2] <= 1e-3).any():
        return image, camera, mask
    uv = pc[:, :2] / pc[:, 2:3] * camera.K[[0, 1], [0, 1]] + camera.K[:2, 2]
    lo = np.clip(uv.min(0), 0, [camera.width, camera.height])
    hi = np.clip(uv.max(0), 0, [camera.width, camera.height])
    scale = work_px / max(float((hi - lo).max()), 1.0)
    if scale >= 1:
        return image, camera, mask
    small = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    if mask is not None:
        mask = cv2.resize(mask, (small.shape[1], small.shape[0]), interpolation=cv2.INTER_NEAREST)
    K = camera.K.copy()
    K[:2, :2] *= scale
    K[:2, 2] = scale * (K[:2, 2] + 0.5) - 0.5     # pixel centres stay pixel centres
    return small, Camera(K, small.shape[1], small.shape[0]), mask


def edge_polish(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose, cfg: EdgeConfig = EdgeConfig(),
                edges=None, mask: np.ndarray | None = None) -> EdgeFit:
    """``pose`` polished on ``image``'s edges (RGB or gray, undistorted to ``camera``); ``edges``:
    ``mesh_edges(obj.mesh)`` where the caller keeps it; ``mask``: the image's pixels that count
    (non-zero; a view cut from a photo), whose own border is no edge. The pose is ``pose`` itself
    where the fit does not stand (see ``EdgeConfig``)."""
    edges = mesh_edges(obj.mesh) if edges is None else edges
    image, camera, mask = _working_scale(image, camera, obj, pose, cfg.work_px, mask)
    pts, dirs = _samples(obj, camera, pose, cfg, edges)
    if len(pts) < cfg.min_points:
        return EdgeFit(pose, 0, len(pts))
    K = camera.K
    uv0, _ = _project(K, pose.R, pose.t, pts)
    margin = cfg.search_px + 4
    x0, y0 = np.maximum(np.floor(uv0.min(0) - margin).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(uv0.max(0) + margin).astype(int) + 1, [camera.width, camera.height])
    if x1 - x0 < 3 or y1 - y0 < 3:
        return EdgeFit(pose, 0, len(pts))
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    gx, gy = _gradients(gray[y0:y1, x0:x1])
    if mask is not None:   # no gradient within 3 px of the mask's border
        keep = cv2.erode((mask[y0:y1, x0:x1] > 0).astype(np.uint8), np.ones((7, 7), np.uint8))
        gx, gy = gx * keep, gy * keep
    R, t = pose.R.copy(), pose.t.copy()
    fx, fy = K[0, 0], K[1, 1]
    for r in range(cfg.rounds):
        reach = max(cfg.search_px / 2**r, 2.0)
        uv, normal = _normals(K, R, t, pts, dirs)
        found = uv[:, None, :] + _search(gx, gy, uv - [x0, y0], normal, reach, cfg.min_gradient, cfg.relative_gradient)[..., None] \
            * normal[:, None, :]                                            # [P x 3 x 2], NaN: none
        for _ in range(cfg.steps):
            uv, pc = _project(K, R, t, pts)
            dist = np.einsum("pkc,pc->pk", found - uv[:, None, :], normal)  # along the normal, per candidate
            pick = np.nanargmin(np.where(np.isnan(dist), np.inf, np.abs(dist)), axis=1)
            res = dist[np.arange(len(pts)), pick]
            ok = np.isfinite(res)
            if ok.sum() < cfg.min_points:
                return EdgeFit(pose, 0, len(pts))
            res, n, p = res[ok], normal[ok], pc[ok]
            scale = max(1.4826 * np.median(np.abs(res)), 0.5)
            u = res / (4.685 * scale)
            w = np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0)
            J = pose_rows(p, n, fx, fy)
            H = J.T @ (w[:, None] * J) + 1e-6 * np.eye(6)
            delta = np.linalg.solve(H, J.T @ (w * res))
            dR = cv2.Rodrigues(delta[:3])[0]
            R, t = dR @ R, dR @ t + delta[3:]
    uv, _ = _project(K, R, t, pts)
    polished = Pose(R, t)
    dist = np.einsum("pkc,pc->pk", found - uv[:, None, :], normal)
    used = int((np.nanmin(np.where(np.isnan(dist), np.inf, np.abs(dist)), axis=1) < 2.0).sum())
    if used < cfg.min_points or moved_too_far(obj, pose, polished, cfg.max_turn_deg, cfg.max_shift):
        return EdgeFit(pose, used, len(pts))
    return EdgeFit(polished, used, len(pts))


def edge_support(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose, cfg: EdgeConfig = EdgeConfig(),
                 edges=None, within_px: float = 2.0) -> tuple[int, int]:
    """How well ``pose`` sits on ``image``'s edges, with no fit: of the mesh's edge samples seen at
    ``pose`` (``edge_polish``'s, at its working scale), how many have an image edge across them
    within ``within_px``, and how many were sampled."""
    edges = mesh_edges(obj.mesh) if edges is None else edges
    image, camera, _ = _working_scale(image, camera, obj, pose, cfg.work_px)
    pts, dirs = _samples(obj, camera, pose, cfg, edges)
    if not len(pts):
        return 0, 0
    uv, normal = _normals(camera.K, pose.R, pose.t, pts, dirs)
    inside = (uv >= 1).all(1) & (uv[:, 0] < camera.width - 2) & (uv[:, 1] < camera.height - 2)
    if not inside.any():
        return 0, int(len(pts))
    gx, gy = _gradients(image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY))
    found = _search(gx, gy, uv[inside], normal[inside], within_px + 1, cfg.min_gradient, cfg.relative_gradient)
    near = (np.abs(np.nan_to_num(found, nan=np.inf)) <= within_px).any(1)
    return int(near.sum()), int(len(pts))
