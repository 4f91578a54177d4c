"""The test views of the paper's evaluation: full views with known poses, rendered over the *test*
background pool, each rotated / translated / scaled and cropped to N x N, stratified so that every
visibility bin from 0.3 to 1.0 (width 0.1) holds about the same number. Seeded; saved and reloaded
as .npz so every model sees exactly the same views."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oovpipe.geometry import Camera, Pose
from oovpipe.objects import ObjectModel
from oovpipe.synth.views import full_view_camera, make_view, render_full_views

BIN_EDGES = np.round(np.arange(0.3, 1.01, 0.1), 2)  # 0.3, 0.4, ..., 1.0
TEST_SEED_OFFSET = 100_003                           # full views never rendered for training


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

    @property
    def camera(self) -> Camera:
        return Camera(self.K, self.width, self.height)

    def pose(self, i: int) -> Pose:
        return Pose(self.R[i], self.t[i])

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, object=self.object, images=self.images, A=self.A, R=self.R, t=self.t,
                            visible=self.visible, K=self.K, size=[self.width, self.height])

    @staticmethod
    def load(path: Path) -> ViewSet:
        z = np.load(path)
        return ViewSet(str(z["object"]), z["images"], z["A"], z["R"], z["t"], z["visible"], z["K"],
                         int(z["size"][0]), int(z["size"][1]))


def make_test_views(obj: ObjectModel, count: int, N: int, seed: int = 0, progress=None) -> ViewSet:
    full_count = max(8, count // 4)
    fulls = render_full_views(obj, full_count, seed + TEST_SEED_OFFSET)
    rng = np.random.default_rng(seed + TEST_SEED_OFFSET + 1)
    nb = len(BIN_EDGES) - 1
    views = []
    for i in range(count):
        lo = BIN_EDGES[i % nb]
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


def bin_of(visible: np.ndarray) -> np.ndarray:
    """Visibility bin index 0..6 for 0.3-0.4 ... 0.9-1.0 (1.0 goes in the top bin; below 0.3: -1)."""
    b = np.floor((np.asarray(visible) - 0.3) / 0.1 + 1e-9).astype(int)
    b[np.asarray(visible) < 0.3] = -1
    return np.minimum(b, len(BIN_EDGES) - 2)
