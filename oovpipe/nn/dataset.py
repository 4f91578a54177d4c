"""Training data: (image N x N, heatmaps n x M x M, metadata) for a given s.

Full views come from the synthetic renderer (train background pool) or from a COCO keypoints
JSON with an image folder. Each sample is a random rotation / translation / scaling of a full
view cropped to N x N (visible fraction spread over 1.0-0.3) with colour jitter; labels are
Gaussians at the scaled points p^s (eq. 2), also for points outside the crop.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.geometry import scale_to_canvas
from oovpipe.heatmaps.onnx import images_to_input
from oovpipe.io.calibration import load_calibration
from oovpipe.io.files import whole
from oovpipe.io.photos import coco_annotations
from oovpipe.io.undistort import Undistorter
from oovpipe.objects import ObjectModel
from oovpipe.objects.textures import texture_density, texture_stack
from oovpipe.pose.symmetry import canonical
from oovpipe.synth.camera_look import LookConfig
from oovpipe.synth.views import (
    CLOSE_DISTANCE,
    FULL_SIZE,
    TURN_DEG,
    FullView,
    View,
    full_view_camera,
    gaussian_heatmaps,
    make_view,
    render_full_views,
)

CACHE_DIR = Path("runs/cache")


def appearance_key(obj: ObjectModel) -> str:
    """8 hex digits that change with anything a render of ``obj`` depends on (mesh, colours,
    keypoints, the textures it uses), so that a cache never serves views of an older object."""
    m = obj.mesh
    h = hashlib.sha1()
    for a in (m.vertices, m.faces, m.colors, m.texture, m.uv, obj.keypoints):
        h.update(np.ascontiguousarray(a).tobytes())
    used = np.unique(m.texture)
    h.update(np.ascontiguousarray(texture_stack()[used]).tobytes())
    h.update(m.picture.tobytes())
    for pyramid in m.pictures:
        h.update(np.ascontiguousarray(pyramid[0]).tobytes())
    h.update(texture_density()[used].tobytes())
    return h.hexdigest()[:8]


def synth_full_views(obj: ObjectModel, count: int, seed: int, progress=None, close_fraction: float = 0.0,
                     close_distance: tuple[float, float] = CLOSE_DISTANCE) -> list[FullView]:
    """Rendered full views, cached on disk under runs/cache (they are the same for every s)."""
    az = "_".join(f"{a:g}" for a in obj.view_azimuth_deg + obj.view_elevation_deg)
    close = f"-close{close_fraction:g}" if close_fraction else ""
    if close_fraction and tuple(close_distance) != CLOSE_DISTANCE:
        close += "-at{:g}_{:g}".format(*close_distance)
    path = CACHE_DIR / f"{obj.name}-{count}-{seed}-{FULL_SIZE}-{az}{close}-{appearance_key(obj)}.npz"
    if path.exists():
        with np.load(path) as z:  # each z[key] reads the whole array again: read each once
            rgb, alpha, kp = z["rgb"], z["alpha"], z["kp"]
            near = z["close"] if "close" in z else np.zeros(len(rgb), bool)
        K = full_view_camera().K
        return [FullView(rgb[i], alpha[i], kp[i], None, bool(near[i]), K) for i in range(len(rgb))]
    views = render_full_views(obj, count, seed, progress, close_fraction, tuple(close_distance))
    with whole(path) as tmp:   # two trainings may render at once: each its own temporary name
        np.savez(tmp, rgb=np.stack([v.rgb for v in views]), alpha=np.stack([v.alpha for v in views]),
                 kp=np.stack([v.keypoints for v in views]), close=np.array([v.close for v in views]))
    return views


def coco_full_views(obj: ObjectModel, coco_json: Path, calib: str | None = None) -> list[FullView]:
    """Full views from COCO keypoints (CVAT / Label Studio export). The category's keypoint names
    must be the object's; every keypoint must be labelled (full views, as in the paper). With the
    photos' calibration ``calib``, each is undistorted as the tracker's frames are and its full view
    carries its pinhole K (for ``make_view``'s rotations)."""
    views = []
    und = und_mask = None   # the calibration's undistorter and its undistorted all-255 mask, made once
    for path, kp in coco_annotations(coco_json, obj):
        if (kp[:, 2] == 0).any():
            continue  # not every point labelled: not a full view
        bgr = cv2.imread(str(path)) if path.is_file() else None
        if bgr is None:
            raise UserError(f"{path}: cannot read image listed in {coco_json}; put it there or fix its file_name")
        h, w = bgr.shape[:2]
        mask = np.full((h, w), 255, np.uint8)
        if calib:
            und = und or Undistorter(load_calibration(calib, (w, h)))
            if (w, h) != (und.raw.width, und.raw.height):
                raise UserError(f"{path}: {w} x {h} px, but {calib} is a {und.raw.width} x {und.raw.height} "
                                "camera; give the calibration these photos were taken with")
            und_mask = und(mask) if und_mask is None else und_mask
            bgr, mask, kp = und(bgr), und_mask, np.column_stack([und.points(kp[:, :2]), kp[:, 2]])
        A = full_view_affine(kp[:, :2], h, w)
        K = None if und is None else np.vstack([A, [0.0, 0.0, 1.0]]) @ und.camera.K
        rgb = cv2.warpAffine(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), A, (FULL_SIZE, FULL_SIZE))
        alpha = cv2.warpAffine(mask, A, (FULL_SIZE, FULL_SIZE))
        views.append(FullView(rgb, alpha, kp[:, :2] @ A[:, :2].T + A[:, 2], None, K=K))
    if not views:
        raise UserError(f"{coco_json}: no annotation has all {len(obj.keypoint_names)} keypoints labelled")
    return views


def full_view_affine(kp: np.ndarray, h: int, w: int) -> np.ndarray:
    """The 2 x 3 map from an h x w photo to its FULL_SIZE full view: a square of twice the
    keypoints' extent around them, at the photo's own resolution where that square is smaller than
    FULL_SIZE (a small object is not shrunk, so its close-ups are as sharp as the tracker's crops of
    the same photo), scaled down where it is larger, and the whole photo at most."""
    inside = kp[(kp[:, 0] >= 0) & (kp[:, 0] < w) & (kp[:, 1] >= 0) & (kp[:, 1] < h)]
    side = float(max(h, w))
    if len(inside) == len(kp):   # the whole object in view: a square around it
        side = float(np.clip(2 * np.ptp(kp, axis=0).max(), FULL_SIZE, side))
    half = side / 2
    # the square's centre: the keypoints' box centre, moved so the square stays on the photo where it fits
    c = (kp.min(0) + kp.max(0)) / 2 if side < max(h, w) else np.array([w / 2, h / 2])
    c = np.array([np.clip(c[0], min(half, w / 2), max(w - half, w / 2)),
                  np.clip(c[1], min(half, h / 2), max(h - half, h / 2))])
    scale = FULL_SIZE / side
    return np.array([[scale, 0, FULL_SIZE / 2 - scale * c[0]], [0, scale, FULL_SIZE / 2 - scale * c[1]]])


@dataclass(frozen=True)
class Batch:
    """``images``: [B x 3 x N x N] float32 in [0, 1]; ``heatmaps``: [B x n x M x M];
    ``keypoints``: [B x n x 2] input px; ``in_image`` [B x n]; ``visible_fraction`` [B]."""

    images: np.ndarray
    heatmaps: np.ndarray
    keypoints: np.ndarray
    in_image: np.ndarray
    visible_fraction: np.ndarray


def labels(view: View, s: float, N: int, M: int, sigma: float) -> np.ndarray:
    return gaussian_heatmaps(scale_to_canvas(view.keypoints, s, N, M), M, sigma)


def _canonical_view(v: View, symmetry: tuple[int, ...]) -> View:
    kp = canonical(v.keypoints, symmetry)
    return v if kp is v.keypoints else replace(v, keypoints=kp, in_image=v.in_image[list(symmetry)])


def make_batch(full_views: list[FullView], indices: np.ndarray, rng: np.random.Generator, s: float, N: int,
               M: int, sigma: float, pool: str = "train", jitter: bool = True, look: LookConfig | None = None,
               symmetry: tuple[int, ...] | None = None, visible: tuple[float, float] = (0.25, 1.0),
               perspective: float = 0.0, rotate: float = 0.0, turn: float = TURN_DEG) -> Batch:
    """``symmetry``: the object's; labels then follow ``pose.symmetry.canonical``; each view's share
    of keypoints in view is drawn evenly from ``visible``; ``perspective``, ``rotate``, ``turn``: see ``make_view``."""
    views = [make_view(full_views, int(i), N, rng, pool, target_vis=rng.uniform(*visible), jitter=jitter, look=look,
                       perspective=perspective, rotate=rotate, turn=turn) for i in indices]
    if symmetry is not None:
        views = [_canonical_view(v, symmetry) for v in views]
    return Batch(images_to_input(np.stack([v.image for v in views])),
                 np.stack([labels(v, s, N, M, sigma) for v in views]),
                 np.stack([v.keypoints for v in views]), np.stack([v.in_image for v in views]),
                 np.array([v.visible_fraction for v in views]))


def split(count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """80/20 train/validation split of full-view indices, fixed by ``seed``."""
    perm = np.random.default_rng(seed + 7919).permutation(count)
    k = int(round(0.8 * count))
    return np.sort(perm[:k]), np.sort(perm[k:])


def batch_picture(batch: Batch, s: float, path: Path, rows: int = 4) -> None:
    """PNG: each row an input image beside the max over its heatmaps, drawn on the zoomed-out canvas
    (the input at scale s in its centre), so a person can check the labels."""
    M = batch.heatmaps.shape[-1]
    tiles = []
    for b in range(min(rows, len(batch.images))):
        img = (batch.images[b].transpose(1, 2, 0) * 255).astype(np.uint8)
        canvas = np.zeros((M, M, 3), np.uint8)
        k = int(round(s * M))
        o = (M - k) // 2
        canvas[o:o + k, o:o + k] = cv2.resize(img, (k, k), interpolation=cv2.INTER_AREA) // 2
        hm = (batch.heatmaps[b].max(0) * 255).astype(np.uint8)
        over = canvas.copy()
        over[..., 0] = np.maximum(over[..., 0], hm)
        cv2.rectangle(over, (o, o), (o + k - 1, o + k - 1), (255, 255, 255), 1)
        tiles.append(np.hstack([cv2.resize(img, (M, M)), over]))
    cv2.imwrite(str(path), cv2.cvtColor(np.vstack(tiles), cv2.COLOR_RGB2BGR))
