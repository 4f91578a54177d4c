"""The pose polished on the object's own pictures: the textured mesh rendered at the estimate (flat
light) is aligned to the image by Gauss-Newton on the gray values (direct, photometric alignment),
with a gain and an offset between the two fitted at each step, Tukey weights, and a coarse blur
before a fine one. Where the view shows little of the object's outline (a close-up of a face) the
edges hold the pose weakly and a face's picture still holds it.

Only the pixels of a face whose render has a picture count (a face left in the object's flat colour,
one its texture never saw, tells nothing), and of those the ones with a gradient in the render, at
least ``edge_px`` inside the textured part (its border's neighbours in the image are unknown)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, project, project_ahead
from oovpipe.objects import ObjectModel
from oovpipe.pose.appearance import render_flat
from oovpipe.pose.edges import _working_scale, moved_too_far, pose_rows

WHEN = ("partial", "always")


@dataclass(frozen=True)
class PictureConfig:
    """The alignment runs on the image scaled so that the object's part in view spans at most
    ``work_px`` (lengths below are in its px), at each of ``blurs`` (Gaussian sigma, px) in turn for
    up to ``steps`` Gauss-Newton steps, over at most ``max_points`` of the render's pixels whose gradient
    is at least ``min_gradient`` gray levels per px. The result stands on ``min_points`` such
    pixels, a normalised cross-correlation with the render of at least ``min_ncc`` and no lower than
    the start's, a turn of at most ``max_turn_deg`` and a move of the object's centre of at most
    ``max_shift`` of its distance; else the polish does not run. A face counts where its render's
    gray values spread by ``flat_std`` or more. The filter's step also keeps its estimate where the
    heatmaps hold the polished pose less than ``keep_score`` times as well (0: never; unlike a
    mesh's edges, a picture tells the object from its turned twins, and in a deep close-up the
    heatmaps are the weaker evidence). ``when``: on every frame ("always") or, in a track, only
    while part of the object is out of the frame ("partial")."""

    def __post_init__(self):
        if self.when not in WHEN:
            raise UserError(f"picture.when {self.when!r}; choose one of {', '.join(WHEN)}")

    work_px: float = 160.0
    blurs: tuple[float, ...] = (2.0, 1.0)
    steps: int = 8
    tol_rad: float = 2e-4        # a blur's steps end once a step turns less than this (and moves as little)
    max_points: int = 3000
    min_gradient: float = 2.0
    edge_px: int = 2
    flat_std: float = 3.0
    min_points: int = 100
    min_ncc: float = 0.7
    max_turn_deg: float = 20.0
    max_shift: float = 0.25
    keep_score: float = 0.0
    when: str = "partial"        # "always", or "partial": only while part of the object is out of the frame


@dataclass(frozen=True)
class PictureFit:
    """``ncc``: the correlation with the render at the start and at the result; ``points``: the
    pixels aligned (0 where too few)."""

    pose: Pose
    ncc: tuple[float, float]
    points: int


def wholly_in_view(camera: Camera, obj: ObjectModel, pose: Pose, margin: float = 2.0) -> bool:
    """Whether the whole mesh at ``pose`` lies in front of the camera and ``margin`` px inside its image."""
    uv = project_ahead(camera, pose, obj.mesh.vertices)   # NaN behind the camera: not inside
    return bool(((uv >= margin) & (uv <= [camera.width - 1 - margin, camera.height - 1 - margin])).all())


def _sample(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return cv2.remap(img, u.astype(np.float32)[:, None], v.astype(np.float32)[:, None], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)[:, 0]


def _ncc(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-9))


def _around(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose, mask: np.ndarray | None, margin: int):
    """``image``, ``camera`` and ``mask`` cut to the object's box at ``pose`` (and the mask's) and
    ``margin`` px around it, inside the image."""
    uv = project(camera, pose, obj.mesh.vertices)
    lo, hi = uv.min(0), uv.max(0)
    if mask is not None:
        ys, xs = np.nonzero(mask)
        if not len(xs):
            return image, Camera(camera.K, 0, 0), mask
        lo, hi = np.maximum(lo, [xs.min(), ys.min()]), np.minimum(hi, [xs.max(), ys.max()])
    x0, y0 = np.clip(np.floor(lo).astype(int) - margin, 0, [camera.width, camera.height])
    x1, y1 = np.clip(np.ceil(hi).astype(int) + margin + 1, 0, [camera.width, camera.height])
    K = camera.K.copy()
    K[0, 2] -= x0
    K[1, 2] -= y0
    cut = (slice(y0, max(y1, y0)), slice(x0, max(x1, x0)))
    return image[cut], Camera(K, max(x1 - x0, 0), max(y1 - y0, 0)), None if mask is None else mask[cut]


def textured_pixels(gray: np.ndarray, face: np.ndarray, cfg: PictureConfig) -> np.ndarray:
    """The render's pixels [H x W] bool on faces with a picture, ``edge_px`` inside their border."""
    faces = np.unique(face[face >= 0])
    pictured = np.zeros(int(face.max()) + 2, bool)
    for f in faces:
        pictured[f] = gray[face == f].std() >= cfg.flat_std
    on = pictured[face] & (face >= 0)
    k = 2 * cfg.edge_px + 1
    return cv2.erode(on.astype(np.uint8), np.ones((k, k), np.uint8)) > 0


def picture_polish(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose,
                   cfg: PictureConfig = PictureConfig(), mask: np.ndarray | None = None) -> PictureFit:
    """``pose`` aligned on ``image`` (RGB or gray, undistorted to ``camera``) by the object's
    pictures; ``mask``: the image's pixels that count (non-zero; a view cut from a photo). The pose
    is ``pose`` itself where the fit does not stand (see ``PictureConfig``)."""
    none = PictureFit(pose, (float("nan"), float("nan")), 0)
    if (pose.apply(obj.mesh.vertices)[:, 2] <= 1e-3).any():
        return none
    image, camera, mask = _working_scale(image, camera, obj, pose, cfg.work_px, mask)
    image, camera, mask = _around(image, camera, obj, pose, mask, margin=int(8 + 3 * max(cfg.blurs)))
    if camera.width < 8 or camera.height < 8:
        return none
    gray = (image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)).astype(np.float32)
    T0, face, depth = render_flat(obj, camera, pose)
    ok = textured_pixels(T0, face, cfg)
    if mask is not None:
        k = 2 * cfg.edge_px + 1
        ok &= cv2.erode((mask > 0).astype(np.uint8), np.ones((k, k), np.uint8)) > 0
    ys, xs = np.nonzero(ok)
    if len(xs) < cfg.min_points:
        return none
    K = camera.K
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    z = depth[ys, xs]
    X = (np.stack([(xs - cx) / fx * z, (ys - cy) / fy * z, z], 1) - pose.t) @ pose.R   # object frame
    R, t = pose.R.copy(), pose.t.copy()

    def project(X, R, t):
        p = X @ R.T + t
        return p, p[:, 0] / p[:, 2] * fx + cx, p[:, 1] / p[:, 2] * fy + cy

    for sigma in cfg.blurs:
        T = cv2.GaussianBlur(T0, (0, 0), sigma)
        img = cv2.GaussianBlur(gray, (0, 0), sigma)
        gT = np.hypot(cv2.Sobel(T, cv2.CV_32F, 1, 0), cv2.Sobel(T, cv2.CV_32F, 0, 1))[ys, xs] / 8
        idx = np.flatnonzero(gT >= cfg.min_gradient)
        if len(idx) < cfg.min_points:
            return none
        idx = idx[np.argsort(-gT[idx])[:cfg.max_points]]
        Xs, Ts = X[idx], T[ys[idx], xs[idx]]
        Ix = cv2.Sobel(img, cv2.CV_32F, 1, 0) / 8
        Iy = cv2.Sobel(img, cv2.CV_32F, 0, 1) / 8
        for _ in range(cfg.steps):
            p, u, v = project(Xs, R, t)
            if (p[:, 2] <= 1e-3).any():
                return none
            Iv, gx, gy = _sample(img, u, v), _sample(Ix, u, v), _sample(Iy, u, v)
            a, b = np.linalg.lstsq(np.stack([Ts, np.ones_like(Ts)], 1), Iv, rcond=None)[0]   # I ~ a T + b
            if a <= 0.05:
                return none
            r = (Iv - b) / a - Ts
            scale = max(1.4826 * float(np.median(np.abs(r))), 1.0)
            w = np.clip(1 - (r / (4.685 * scale)) ** 2, 0, None) ** 2
            J = pose_rows(p, np.stack([gx, gy], 1) / a, fx, fy)     # the residual moves with the image's gradient
            H = J.T @ (w[:, None] * J)
            if not np.isfinite(H).all() or np.trace(H) <= 0:
                return none
            H += 1e-9 * np.trace(H) * np.eye(6)
            delta = -np.linalg.solve(H, J.T @ (w * r))
            dR = cv2.Rodrigues(delta[:3])[0]
            R, t = dR @ R, dR @ t + delta[3:]
            if np.linalg.norm(delta[:3]) < cfg.tol_rad and np.linalg.norm(delta[3:]) < cfg.tol_rad * p[:, 2].mean():
                break   # this blur's fit has settled
    # the correlations at the finest blur, over its pixels
    before = _ncc(_sample(img, *project(Xs, pose.R, pose.t)[1:]), Ts)
    after = _ncc(_sample(img, *project(Xs, R, t)[1:]), Ts)
    polished = Pose(R, t)
    if after < cfg.min_ncc or after < before or moved_too_far(obj, pose, polished, cfg.max_turn_deg, cfg.max_shift):
        return PictureFit(pose, (before, after), 0)
    return PictureFit(polished, (before, after), len(idx))


def picture_agreement(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose,
                      cfg: PictureConfig = PictureConfig()) -> tuple[float, int]:
    """How well ``image`` looks like the object's render at ``pose``, with no fit: the normalised
    cross-correlation over the render's pictured pixels of gradient ``min_gradient`` or more, at
    ``picture_polish``'s working scale and finest blur, and how many pixels it spans (nan, 0 where
    fewer than ``min_points``: no face in view has a picture)."""
    if (pose.apply(obj.mesh.vertices)[:, 2] <= 1e-3).any():
        return float("nan"), 0
    image, camera, _ = _working_scale(image, camera, obj, pose, cfg.work_px)
    image, camera, _ = _around(image, camera, obj, pose, None, margin=int(8 + 3 * max(cfg.blurs)))
    if camera.width < 8 or camera.height < 8:
        return float("nan"), 0
    gray = (image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)).astype(np.float32)
    T0, face, _ = render_flat(obj, camera, pose)
    sigma = min(cfg.blurs)
    T, img = cv2.GaussianBlur(T0, (0, 0), sigma), cv2.GaussianBlur(gray, (0, 0), sigma)
    gT = np.hypot(cv2.Sobel(T, cv2.CV_32F, 1, 0), cv2.Sobel(T, cv2.CV_32F, 0, 1)) / 8
    ok = textured_pixels(T0, face, cfg) & (gT >= cfg.min_gradient)
    if ok.sum() < cfg.min_points:
        return float("nan"), 0
    return _ncc(img[ok], T[ok]), int(ok.sum())
