"""How much an image looks like the object at a pose: the normalised cross-correlation of the
image's gray values with the object rendered there in flat light, over the object's pixels. It
tells a pose from its twin (``pose/symmetry.py``) and a target from its shifts by a square
(``pose/target.py``).

Rendering is the cost. A flat object (a printed target, its mesh in a thin slab at z = 0 with its
face towards +z) is rendered once from straight above (``TopView``), and each pose then warps that
view by its plane's homography; the image is prepared once for all the poses asked about. Other
objects, and poses that see a flat one from behind or cut it by the camera's plane, are rendered
per pose."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose
from oovpipe.objects import ObjectModel
from oovpipe.raster import flat, rasterise

MATCH_SIDE = 320     # the comparison uses at most this many pixels along the longer side
FLAT_RATIO = 0.02    # a mesh at most this thick for its extent is flat (its sides are not drawn)
TOP_SIDE = 512       # the top view's pixels along the object's longer side
NEAR = 0.02          # metres; a flat object must lie this far ahead of the camera to be warped


def _shrink(width: int, height: int) -> tuple[np.ndarray, int, int]:
    """The 3x3 pixel map (pixel centres kept) that fits ``width`` x ``height`` into ``MATCH_SIDE``, and the new size."""
    f = min(1.0, MATCH_SIDE / max(width, height))
    w, h = max(1, round(width * f)), max(1, round(height * f))
    fx, fy = w / width, h / height
    return np.array([[fx, 0, (fx - 1) / 2], [0, fy, (fy - 1) / 2], [0, 0, 1.0]]), w, h


def render_flat(obj: ObjectModel, camera: Camera, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The object at ``pose`` in flat light: gray values [H x W] float32, face index [H x W] (-1:
    background) and depth [H x W] (inf: background)."""
    face, uv, depth = rasterise(obj.mesh, camera, pose)
    rgb = flat(obj.mesh, face, uv, np.zeros((camera.height, camera.width, 3), np.uint8))
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32), face, depth


def _render_gray(obj: ObjectModel, camera: Camera, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """The object's gray values [H x W] float32 in flat light at ``pose``, and its pixels [H x W] bool."""
    gray, face, _ = render_flat(obj, camera, pose)
    return gray, face >= 0


@dataclass(frozen=True)
class TopView:
    """A flat object rendered once from straight above: ``levels`` gray [h x w] float32, each half
    the size of the one before (the object's values carried one pixel beyond its edge, so that
    bilinear samples at the edge do not fade into the background); ``mask`` [h x w] uint8 the
    object's pixels at level 0; ``G`` [3 x 3] level-0 px -> the object's plane (x, y, 1) m;
    ``box`` [8 x 3] the mesh's bounding box."""

    levels: tuple[np.ndarray, ...]
    mask: np.ndarray
    G: np.ndarray
    box: np.ndarray


_TOP_VIEWS: dict[int, tuple[ObjectModel, TopView | None]] = {}   # by id(obj); holding obj keeps its id


def top_view(obj: ObjectModel) -> TopView | None:
    """The object's ``TopView`` (made once per object), or None where its mesh is not flat."""
    if id(obj) not in _TOP_VIEWS:
        _TOP_VIEWS[id(obj)] = (obj, _make_top_view(obj))
    return _TOP_VIEWS[id(obj)][1]


def _make_top_view(obj: ObjectModel) -> TopView | None:
    v = obj.mesh.vertices
    lo, hi = v.min(0), v.max(0)
    extent = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    if extent <= 0 or hi[2] - lo[2] > FLAT_RATIO * extent or abs(hi[2]) > FLAT_RATIO * extent:
        return None
    px_m = extent / TOP_SIDE
    D = 100 * extent                      # far: the slab's depth changes the scale by < 1e-3
    f = D / px_m
    w, h = int(np.ceil((hi[0] - lo[0]) / px_m)) + 4, int(np.ceil((hi[1] - lo[1]) / px_m)) + 4
    cx, cy = (w - 1) / 2, (h - 1) / 2
    mid = (lo + hi) / 2
    R = np.diag([1.0, -1.0, -1.0])        # looking down at the +z face: image x along x, image y along -y
    pose = Pose(R, np.array([-mid[0], mid[1], D]))
    gray, inside = _render_gray(obj, Camera(np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]]), w, h), pose)
    G = np.array([[px_m, 0, mid[0] - cx * px_m], [0, -px_m, mid[1] + cy * px_m], [0, 0, 1.0]])
    m = inside.astype(np.float32)
    levels, g, mk = [], gray * m, m
    while True:
        # normalised by the mask: a pixel at the edge holds the object's mean, and one ring beyond it too
        num, den = cv2.blur(g, (3, 3)), cv2.blur(mk, (3, 3))
        lev = np.where(mk > 0, g / np.maximum(mk, 1e-6), num / np.maximum(den, 1e-6)).astype(np.float32)
        levels.append(lev)
        if min(g.shape) < 16:
            break
        size = ((g.shape[1] + 1) // 2, (g.shape[0] + 1) // 2)
        g, mk = cv2.resize(g, size, interpolation=cv2.INTER_AREA), cv2.resize(mk, size, interpolation=cv2.INTER_AREA)
    box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return TopView(tuple(levels), inside.astype(np.uint8), G, box)


def _level_px(L: int, shape0: tuple[int, int], shape: tuple[int, int]) -> np.ndarray:
    """Level-L px -> level-0 px (pixel centres kept) for a level of ``shape`` made from ``shape0``."""
    fx, fy = shape0[1] / shape[1], shape0[0] / shape[0]
    return np.array([[fx, 0, (fx - 1) / 2], [0, fy, (fy - 1) / 2], [0, 0, 1.0]])


class _Gray:
    """The image's gray values shrunk to ``MATCH_SIDE`` and the maps between it and ``camera``'s
    full frame (``A``: the image is this affine crop of the camera's view), made once for all the
    poses compared on it."""

    def __init__(self, image: np.ndarray, camera: Camera, A: np.ndarray | None):
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32) if image.ndim == 3 else image.astype(np.float32)
        self.Si, self.w, self.h = _shrink(gray.shape[1], gray.shape[0])
        if (self.w, self.h) != gray.shape[::-1]:
            gray = cv2.resize(gray, (self.w, self.h), interpolation=cv2.INTER_AREA)
        self.gray = gray
        self.Sc, self.cw, self.ch = _shrink(camera.width, camera.height)
        self.A3 = np.vstack([A, [0, 0, 1]]) if A is not None else np.eye(3)
        self.warped = A is not None or (self.w, self.h) != (self.cw, self.ch)
        # full camera px -> small image px
        self.to_small = self.Si @ self.A3
        self.in_camera = None   # the small image's pixels inside the camera's frame (only a crop's can be outside)
        if self.warped:
            M = (self.to_small @ np.linalg.inv(self.Sc))[:2]
            self.in_camera = cv2.warpAffine(np.ones((self.ch, self.cw), np.uint8), M, (self.w, self.h),
                                            flags=cv2.INTER_NEAREST) > 0

    def ncc(self, ref: np.ndarray, mask: np.ndarray, at: tuple[int, int] = (0, 0)) -> float:
        """The correlation of ``ref`` with the image over ``mask``, both of a box whose top-left is ``at``."""
        if mask.sum() < 16:
            return 0.0
        x0, y0 = at
        a, b = self.gray[y0:y0 + mask.shape[0], x0:x0 + mask.shape[1]][mask], ref[mask]
        a, b = a - a.mean(), b - b.mean()
        den = np.sqrt((a * a).sum() * (b * b).sum())
        return float((a * b).sum() / den) if den > 0 else 0.0


def _rendered(g: _Gray, obj: ObjectModel, camera: Camera, pose: Pose) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """The object rendered at ``pose`` into the small image: (gray, mask, (0, 0)), the whole image."""
    ref, mask = _render_gray(obj, Camera(g.Sc @ camera.K, g.cw, g.ch), pose)
    if g.warped:
        # small camera px -> full camera px -> (A) image px -> small image px
        M = (g.to_small @ np.linalg.inv(g.Sc))[:2]
        ref = cv2.warpAffine(ref, M, (g.w, g.h), flags=cv2.INTER_LINEAR)
        mask = cv2.warpAffine(mask.astype(np.uint8), M, (g.w, g.h), flags=cv2.INTER_NEAREST) > 0
    return ref, mask, (0, 0)


def _warped(g: _Gray, top: TopView, camera: Camera, pose: Pose) -> tuple[np.ndarray, np.ndarray, tuple[int, int]] | None:
    """The top view warped by the plane's homography into the small image: (gray, mask) over the
    object's bounding box, and that box's top-left corner (x0, y0) in the small image; trilinear
    between the two levels around the view's scale at the object's centre; None where the pose sees
    the object from behind or not wholly ahead of the camera (then it is rendered)."""
    if pose.camera_centre()[2] <= 0 or (pose.apply(top.box)[:, 2] <= NEAR).any():
        return None
    H = g.to_small @ camera.K @ np.column_stack([pose.R[:, 0], pose.R[:, 1], pose.t]) @ top.G   # level-0 px -> small px
    # level-0 px per small px at the object's centre: the longer step, as the renderer's mip level
    c = np.linalg.inv(top.G) @ np.array([*top.box[:, :2].mean(0), 1.0])
    p = H @ c
    J = (H[:2, :2] * p[2] - np.outer(p[:2], H[2, :2])) / p[2] ** 2   # d(small px) / d(level-0 px)
    try:
        step = float(np.linalg.norm(np.linalg.inv(J), axis=0).max())
    except np.linalg.LinAlgError:
        return None
    level = float(np.clip(np.log2(max(step, 1e-6)), 0, len(top.levels) - 1))
    lo = int(np.floor(level))
    frac = level - lo
    # only the object's bounding box in the small image is warped: the rest is not its pixels
    h0, w0 = top.mask.shape
    corners = np.array([[-0.5, -0.5, 1], [w0 - 0.5, -0.5, 1], [w0 - 0.5, h0 - 0.5, 1], [-0.5, h0 - 0.5, 1]]) @ H.T
    uv = corners[:, :2] / corners[:, 2:]
    x0, y0 = np.clip(np.floor(uv.min(0)).astype(int) - 1, 0, [g.w, g.h])
    x1, y1 = np.clip(np.ceil(uv.max(0)).astype(int) + 2, 0, [g.w, g.h])
    if x1 <= x0 or y1 <= y0:
        return np.zeros((0, 0), np.float32), np.zeros((0, 0), bool), (0, 0)
    H = np.array([[1.0, 0, -x0], [0, 1, -y0], [0, 0, 1]]) @ H
    size = (int(x1 - x0), int(y1 - y0))
    shape0 = top.levels[0].shape

    def warp(L):
        img = top.levels[L]
        return cv2.warpPerspective(img, H @ _level_px(L, shape0, img.shape), size, flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_REPLICATE)

    ref = warp(lo)
    if frac > 0 and lo + 1 < len(top.levels):
        ref = ref * (1 - frac) + warp(lo + 1) * frac
    mask = cv2.warpPerspective(top.mask, H, size, flags=cv2.INTER_NEAREST) > 0
    if g.in_camera is not None:
        mask &= g.in_camera[y0:y1, x0:x1]
    return ref, mask, (int(x0), int(y0))


def appearance_scores(image: np.ndarray, camera: Camera, obj: ObjectModel, poses: list[Pose],
                      A: np.ndarray | None = None) -> list[float]:
    """``appearance_match`` of each of ``poses`` on one image, the image prepared once."""
    g = _Gray(image, camera, A)
    top = top_view(obj)
    out = []
    for pose in poses:
        got = _warped(g, top, camera, pose) if top is not None else None
        out.append(g.ncc(*(got if got is not None else _rendered(g, obj, camera, pose))))
    return out


def appearance_match(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose, A: np.ndarray | None = None) -> float:
    """Normalised cross-correlation of the image's gray values with the object at ``pose`` (flat
    light) over the object's pixels, both at most ``MATCH_SIDE`` px wide (the pattern's squares
    stay several pixels across); ``A``: the image is this affine crop of ``camera``'s view."""
    return appearance_scores(image, camera, obj, [pose], A)[0]
