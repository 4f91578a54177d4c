"""The test views of the paper's evaluation: full views with known poses, rendered over the *test*
background pool, each rotated / translated / scaled and cropped to N x N, stratified so that every
visibility bin from 0.3 to 1.0 (width 0.1) holds about the same number. Seeded; saved and reloaded
as .npz so every model sees exactly the same views."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from oovpipe.evaluate.bins import PAPER
from oovpipe.geometry import Camera, Pose, apply_affine
from oovpipe.io.files import whole
from oovpipe.objects import ObjectModel
from oovpipe.synth.views import FullView, full_view_camera, make_view, render_full_views, sample_affine

TEST_SEED_OFFSET = 100_003                           # full views never rendered for training


def save_npz(path: Path, compressed: bool = False, **arrays) -> None:
    """``np.savez`` by way of a temporary name, so that a run stopped while it writes leaves the old
    file or none, never half of one (``compare`` trusts its caches by name)."""
    with whole(path) as tmp:
        (np.savez_compressed if compressed else np.savez)(tmp, **arrays)


@dataclass(frozen=True)
class ViewSet:
    """``images``: [V x N x N x 3] uint8; ``A``: [V x 2 x 3] full-view px -> input px;
    ``R``, ``t``: [V x 3 x 3], [V x 3] T_cam_obj of the full view; ``visible``: [V];
    ``K``: the full-view intrinsics (``width`` x ``height``)."""

    object: str
    images: np.ndarray
    A: np.ndarray
    R: np.ndarray
    t: np.ndarray
    visible: np.ndarray
    K: np.ndarray
    width: int
    height: int
    source: np.ndarray | None = None    # [V] index of the photo a view was cut from (photo views)
    photos: np.ndarray | None = None    # [P x H x W x 3] the undistorted photos themselves

    @property
    def camera(self) -> Camera:
        return Camera(self.K, self.width, self.height)

    def subset(self, idx: np.ndarray) -> ViewSet:
        """The views ``idx`` (indices into this set), with the same photos."""
        return ViewSet(self.object, self.images[idx], self.A[idx], self.R[idx], self.t[idx], self.visible[idx], self.K,
                       self.width, self.height, None if self.source is None else self.source[idx], self.photos)

    def pose(self, i: int) -> Pose:
        return Pose(self.R[i], self.t[i])

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        extra = {} if self.source is None else {"source": self.source, "photos": self.photos}
        save_npz(path, True, object=self.object, images=self.images, A=self.A, R=self.R, t=self.t,
                 visible=self.visible, K=self.K, size=[self.width, self.height], **extra)

    @staticmethod
    def load(path: Path) -> ViewSet:
        z = np.load(path)
        return ViewSet(str(z["object"]), z["images"], z["A"], z["R"], z["t"], z["visible"], z["K"],
                       int(z["size"][0]), int(z["size"][1]), z["source"] if "source" in z else None,
                       z["photos"] if "photos" in z else None)


def make_test_views(obj: ObjectModel, count: int, N: int, seed: int = 0, progress=None) -> ViewSet:
    full_count = max(8, count // 4)
    fulls = render_full_views(obj, full_count, seed + TEST_SEED_OFFSET)
    rng = np.random.default_rng(seed + TEST_SEED_OFFSET + 1)
    nb = len(PAPER)
    views = []
    for i in range(count):
        lo = PAPER.edges[i % nb]
        # aim at the bin centre and accept only views inside the bin, so that bins fill evenly
        v = make_view(fulls, i % full_count, N, rng, "test", target_vis=float(lo + 0.05), tries=200, tol=0.045)
        views.append(v)
        if progress:
            progress(i)
    cam = full_view_camera()
    return ViewSet(obj.name, np.stack([v.image for v in views]), np.stack([v.A for v in views]),
                     np.stack([fulls[v.full_index].pose.R for v in views]),
                     np.stack([fulls[v.full_index].pose.t for v in views]),
                     np.array([v.visible_fraction for v in views]), cam.K, cam.width, cam.height)


def photo_visible_fraction(kp_in: np.ndarray, A: np.ndarray, width: int, height: int, N: int) -> float:
    """The paper's visible fraction for a crop of a photo: the share of the keypoints' convex hull
    (input px) that lies inside the N x N crop *and* inside the photo (a crop reaching past the
    photo's edge sees nothing there)."""
    pts = np.asarray(kp_in, np.float32)
    if not np.isfinite(pts).all():
        return 0.0
    hull = cv2.convexHull(pts)
    area = cv2.contourArea(hull)
    if area <= 1e-9:
        return 0.0
    crop = np.array([[0, 0], [N, 0], [N, N], [0, N]], np.float32)
    photo = apply_affine(A, np.array([[0, 0], [width, 0], [width, height], [0, height]], float)).astype(np.float32)
    if cv2.contourArea(photo, oriented=True) < 0:
        photo = photo[::-1].copy()
    a, inter = cv2.intersectConvexConvex(hull, crop)
    if a <= 0:
        return 0.0
    b, _ = cv2.intersectConvexConvex(inter.astype(np.float32), photo)
    return float(b / area)


def make_photo_views(photos, camera: Camera, obj: ObjectModel, count: int, N: int, seed: int = 0,
                     progress=None) -> ViewSet:
    """The same protocol on labelled real photos (``io.photos.LabelledPhoto``): each view a random
    rotation, zoom and shift of one (undistorted) photo cropped to N x N, stratified over the
    visibility bins 0.3-1.0 by ``photo_visible_fraction``; the photos taken in turn."""
    rng = np.random.default_rng(seed + TEST_SEED_OFFSET + 2)
    fulls = [FullView(p.image, np.full(p.image.shape[:2], 255, np.uint8), p.keypoints, p.pose) for p in photos]
    nb = len(PAPER)
    images, As, vis, src = [], [], [], []
    for i in range(count):
        k = i % len(fulls)
        target = float(PAPER.edges[i % nb] + 0.05)
        best = None
        for _ in range(300):
            A, _ = sample_affine(fulls[k], N, rng)
            v = photo_visible_fraction(apply_affine(A, fulls[k].keypoints), A, camera.width, camera.height, N)
            if best is None or abs(v - target) < abs(best[1] - target):
                best = (A, v)
            if abs(v - target) <= 0.045:
                break
        A, v = best
        images.append(cv2.warpAffine(fulls[k].rgb, A, (N, N), flags=cv2.INTER_AREA if A[0, 0] < 1 else cv2.INTER_LINEAR))
        As.append(A)
        vis.append(v)
        src.append(k)
        if progress:
            progress(i)
    return ViewSet(obj.name, np.stack(images), np.stack(As), np.stack([photos[k].pose.R for k in src]),
                   np.stack([photos[k].pose.t for k in src]), np.array(vis), camera.K, camera.width, camera.height,
                   np.array(src), np.stack([p.image for p in photos]))

