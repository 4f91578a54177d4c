"""A printed chessboard target polishes a pose by its own corners: the inner corners that the
pose puts in the image are found there to sub-pixel (``cv2.cornerSubPix``, a window of a third of
a square, so that a corner cannot jump to its neighbour), and the pose is solved again on them (IPPE, then LM),
twice. Nine heatmap peaks fix a board's tilt poorly; its corners in view fix it well, also when
most of the board is out of the image. A tracker follows them from frame to frame
(``corner_follow``)."""

from __future__ import annotations

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, affine_scale, apply_affine, invert_affine, project
from oovpipe.objects import ObjectModel
from oovpipe.pose.appearance import appearance_scores
from oovpipe.pose.solvers import other_tilts, solve_pnp

CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
MIN_CORNERS = 6
FOUND_SHARE = 0.5   # a pose rests on the corners when this share of those it puts in the image is found


def corner_polish(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose | None,
                  A: np.ndarray | None = None, rounds: int = 3) -> tuple[Pose | None, int]:
    """(``pose`` refined on the target's inner corners found in ``image`` (``camera``'s frame, or
    its crop by the affine ``A``), how many corners it rests on (``_resting``)); (``pose``, 0)
    when the object has no target or too few corners are found. Its twin is polished too, and of
    the result, its twin and both shifted by a square (which rest on the same corners) the pixels
    pick one (``pose.appearance``)."""
    if pose is None or obj.target_corners is None:
        return pose, 0
    tries = [pose] + other_tilts(camera, obj, pose)   # a board's tilt is what nine peaks fix worst
    if obj.symmetry is not None and not _twin_keeps_grid(obj):   # (else the twin's polish is the polish's twin)
        from oovpipe.pose.symmetry import twin

        tries += [twin(p, obj) for p in tries]
    corners = _ImageCorners(image)   # one corner search of the image for every try and round
    polished = [_polish(corners, camera, obj, p, A, rounds) for p in tries]
    best, used, inside = max(polished, key=lambda r: r[1])
    if used < MIN_CORNERS:
        return pose, 0
    # the grid shifted by a square, and the twin, rest on the same corners: the pixels decide
    from oovpipe.pose.symmetry import twin

    q = obj.target_square
    cands = [best.compose(Pose(np.eye(3), np.array([dx * q, dy * q, 0.0]))) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]
    if obj.symmetry is not None:
        cands += [twin(c, obj) for c in cands]
    best = cands[int(np.argmax(appearance_scores(image, camera, obj, cands, A)))]
    return best, _resting(used, inside)


def _twin_keeps_grid(obj: ObjectModel) -> bool:
    """Whether the symmetry's motion takes the target's inner corners onto themselves (a centred
    grid turned by 180 degrees): a pose and its twin then put the same corners in view."""
    from oovpipe.pose.symmetry import symmetry_transform

    grid = obj.target_grid()
    moved = symmetry_transform(obj).apply(grid)
    gap = np.linalg.norm(moved[:, None, :] - grid[None], axis=2).min(1)
    return bool(gap.max() <= 1e-6 * obj.diameter)


def corner_follow(image: np.ndarray, camera: Camera, obj: ObjectModel, previous: Pose,
                  rounds: int = 3) -> tuple[Pose, int]:
    """A tracker's polish from the previous frame's pose, which rested on the corners: (the pose
    on this frame's corners, how many it rests on (``_resting``)). A board cannot move by a
    square between frames, while an estimate from heatmaps of a periodic pattern seen in part can
    sit a square off."""
    pose, used, inside = _polish(_ImageCorners(image), camera, obj, previous, None, rounds, afresh=False)
    return pose, _resting(used, inside)


def _resting(used: int, inside: int) -> int:
    """``used`` corners when a pose rests on them (at least ``MIN_CORNERS``, and ``FOUND_SHARE`` of
    the ``inside`` ones it puts in the image), else 0."""
    return used if used >= max(MIN_CORNERS, FOUND_SHARE * inside) else 0


def native_view(photo: np.ndarray, A: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """The field of view of the N x N crop ``A`` of ``photo`` at the photo's own resolution: (image, its affine)."""
    scale = affine_scale(A)
    An = A / scale
    size = int(np.ceil(N / scale))
    return cv2.warpAffine(photo, An, (size, size), flags=cv2.INTER_LINEAR), An


class _ImageCorners:
    """An image's gray levels and its corner features (``cv2.goodFeaturesToTrack``), searched once
    per spacing: the search over the whole image is the polish's main cost, and its rounds ask
    at the spacing of the first."""

    def __init__(self, image: np.ndarray):
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        self.gray = gray.astype(np.float32)
        self._found: dict[tuple[int, float], np.ndarray | None] = {}

    def features(self, count: int, spacing: float) -> np.ndarray | None:
        """Up to ``count`` corners [n x 2] at least ``spacing`` px apart (3 at least), or None."""
        key = (count, max(3.0, spacing))
        if key not in self._found:
            f = cv2.goodFeaturesToTrack(self.gray, count, 0.02, key[1])
            self._found[key] = None if f is None else f.reshape(-1, 2)
        f = self._found[key]
        return None if f is None else f.copy()


def _polish(corners: _ImageCorners, camera: Camera, obj: ObjectModel, pose: Pose, A: np.ndarray | None,
            rounds: int, afresh: bool = True) -> tuple[Pose, int, int]:
    """(the polished pose, how many corners it rests on, how many it puts in the image).
    ``afresh``: each round from IPPE on the corners; else by LM from ``pose``, whose tilt is known
    (a few corners close up fit either tilt about equally)."""
    gray = corners.gray
    h, w = gray.shape
    grid = obj.target_grid()
    step = np.array([obj.target_square, 0.0, 0.0])
    to_img = (lambda p: apply_affine(A, p)) if A is not None else (lambda p: p)
    from_img = (lambda p: apply_affine(invert_affine(A), p)) if A is not None else (lambda p: p)
    best, used, inside, spacing = pose, 0, 0, None
    for _ in range(rounds):
        ahead = best.apply(grid)[:, 2] > 0
        uv = to_img(project(camera, best, grid))
        side = np.linalg.norm(to_img(project(camera, best, grid + step)) - uv, axis=1)  # a square, image px
        win = int(np.clip(np.median(side[ahead]) / 3, 2, 40)) if ahead.any() else 2
        inside = ahead & (uv[:, 0] > win + 1) & (uv[:, 0] < w - win - 2) & (uv[:, 1] > win + 1) & (uv[:, 1] < h - win - 2)
        if inside.sum() < MIN_CORNERS:
            return best, used, int(inside.sum())
        # the image's own corners (not the predictions refined in place: where cornerSubPix finds
        # no saddle it leaves a prediction where it was, which would only confirm the pose)
        spacing = spacing or 0.4 * float(np.median(side[ahead]))   # the first round's: one search per polish
        feats = corners.features(4 * len(grid), spacing)
        if feats is None or len(feats) < MIN_CORNERS:
            return best, used, int(inside.sum())
        nearest = np.linalg.norm(uv[inside][:, None, :] - feats[None], axis=2).argmin(1)
        # to sub-pixel only the features next to a predicted corner (a window of a third of a
        # square is costly over every feature of the image)
        picked = np.unique(nearest)
        feats[picked] = cv2.cornerSubPix(gray, feats[picked].reshape(-1, 1, 2).astype(np.float32), (win, win), (-1, -1),
                                         CRITERIA).reshape(-1, 2)
        found = feats[nearest]
        near = np.linalg.norm(uv[inside] - found, axis=1) < 0.4 * side[inside]
        if near.sum() < MIN_CORNERS:
            return best, used, int(inside.sum())
        pts3 = grid[inside][near].astype(np.float64)
        pts2 = from_img(found[near].astype(np.float64))
        # a corner that snapped to its neighbour breaks the plane's homography: keep its inliers
        # (the tolerance grows with the squares: a close-up's corners are blurred over more pixels)
        _, inl = cv2.findHomography(pts3[:, :2], pts2, cv2.RANSAC, max(1.5, float(np.median(side[inside])) / 60))
        if inl is None or inl.sum() < MIN_CORNERS:
            return best, used, int(inside.sum())
        keep = inl.ravel() > 0
        pts3, pts2 = pts3[keep], pts2[keep]
        # IPPE afresh unless the pose's tilt is known (LM from a wrong tilt would keep it), then LM
        start = (solve_pnp(pts3, pts2, camera.K) or best) if afresh else best
        rvec, tvec = cv2.solvePnPRefineLM(pts3, pts2, camera.K, None, cv2.Rodrigues(start.R)[0],
                                          start.t.reshape(3, 1).astype(np.float64).copy())
        polished = Pose.from_rotvec(rvec.ravel(), tvec.ravel())
        if not np.isfinite(polished.t).all() or (polished.apply(grid)[:, 2] <= 0).any():
            return best, used, int(inside.sum())
        best, used = polished, len(pts3)
    return best, used, int(inside.sum())
