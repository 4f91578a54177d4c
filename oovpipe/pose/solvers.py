"""PnP solvers for the pose stages: RANSAC PnP with LM refinement on 2D-3D correspondences.

Two solvers behind one call, chosen by the geometry of the points that take part, never by the
object's name: points that span 3D go to OpenCV's RANSAC with SQPnP; coplanar points (a board, the
keys of a keyboard, or four seat corners of a chair that alone are confident: ``is_planar``) to
IPPE (Collins & Bartoli 2014) inside a RANSAC of our own. OpenCV's RANSAC fits its samples with
EPnP, which is degenerate on a plane: on perfect heatmaps of a flat plate it missed about a third
of the paper's test views (``tests/test_planar_pnp.py``). IPPE gives the two poses a plane's image
allows, and ``choose_planar`` picks one.
"""

from __future__ import annotations

from functools import lru_cache
from itertools import combinations
from math import comb

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, project, rotation_deg
from oovpipe.objects import ObjectModel

PLANAR_RATIO = 1e-3   # smallest / largest singular value of the centred points at or below which they are a plane


def is_planar(pts3: np.ndarray, ratio: float = PLANAR_RATIO) -> bool:
    """Whether the points [n x 3] lie in one plane: the smallest singular value of the centred
    points at most ``ratio`` times the largest (scale-free; any object, any plane)."""
    pts3 = np.asarray(pts3, float)
    if len(pts3) < 3:
        return True
    sv = np.linalg.svd(pts3 - pts3.mean(0), compute_uv=False)
    return bool(sv[-1] <= ratio * sv[0])


def _residuals(pts3: np.ndarray, pts2: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray):
    """Reprojection errors [n] (px) and depths [n] of ``pts3`` under (R, t)."""
    pc = pts3 @ R.T + t
    z = pc[:, 2]
    uv = pc[:, :2] / np.maximum(z, 1e-9)[:, None] @ K[:2, :2].T + K[:2, 2]
    return np.linalg.norm(uv - pts2, axis=1), z


def _residuals_batch(pts3: np.ndarray, pts2: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray):
    """``_residuals`` of several poses at once, R [m x 3 x 3], t [m x 3]: errors and depths [m x n]."""
    pc = pts3 @ R.transpose(0, 2, 1) + t[:, None, :]
    z = pc[..., 2]
    uv = pc[..., :2] / np.maximum(z, 1e-9)[..., None] @ K[:2, :2].T + K[:2, 2]
    return np.linalg.norm(uv - pts2, axis=2), z


def plane_frame(pts3: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], float]:
    """((R_pl, c), tol): ``(p - c) @ R_pl.T`` puts coplanar points [n x 3] in their own plane
    z = 0 (c their centroid; R_pl's rows: the plane's two main axes and its normal,
    right-handed); ``tol``: 1e-3 of their extent, the distance within which points count as
    on a line."""
    c = pts3.mean(0)
    Vt = np.linalg.svd(pts3 - c)[2]
    if np.linalg.det(Vt) < 0:
        Vt[2] *= -1
    return (Vt, c), 1e-3 * float(np.ptp((pts3 - c) @ Vt.T, axis=0).max())


@lru_cache(maxsize=64)
def _pair_indices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.triu_indices(n, 1)``, made once per n (the RANSAC asks for n = 4 thousands of times)."""
    return np.triu_indices(n, 1)


def _on_one_line(local2: np.ndarray, tol: float) -> np.ndarray | None:
    """The indices of the points [n x 2] that lie (within ``tol``) on a line holding all but at
    most one of them, or None: without four points of which no three are collinear a plane's
    homography, and so IPPE, is undetermined."""
    i, j = _pair_indices(len(local2))
    d = local2[j] - local2[i]                                        # [pairs x 2]
    norm = np.hypot(d[:, 0], d[:, 1])
    rel = local2[None, :, :] - local2[i][:, None, :]                 # [pairs x n x 2]
    dist = np.abs(d[:, None, 0] * rel[..., 1] - d[:, None, 1] * rel[..., 0]) / np.maximum(norm, 1e-12)[:, None]
    on = (dist <= tol) & (norm > tol)[:, None]
    full = np.flatnonzero(on.sum(1) >= len(local2) - 1)
    return np.flatnonzero(on[full[0]]) if len(full) else None


def _planar_poses(pts3: np.ndarray, pts2: np.ndarray, K: np.ndarray, plane: tuple[np.ndarray, np.ndarray],
                  tol: float) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The poses that coplanar points [n >= 4] allow, as (R, t, RMS reprojection px), best first:
    IPPE's two; or, when all but one lie on a line, P3P's (up to four) on a triangle that is not
    flat, judged by all the points. ``plane``, ``tol``: their ``plane_frame``.

    The points go to OpenCV in their plane's own frame: OpenCV 5.1's IPPE fits a plane that is not
    z = 0 wrongly for some point sets (RMS 70 px on five exact projections that it fits to 0 px
    once moved to z = 0)."""
    R_pl, c = plane
    local = (pts3 - c) @ R_pl.T
    local[:, 2] = 0.0
    line = _on_one_line(local[:, :2], tol)
    if line is None:
        flags, use = cv2.SOLVEPNP_IPPE, np.arange(len(pts3))
    elif len(line) < len(pts3):
        off = next(k for k in range(len(pts3)) if k not in line)
        # OpenCV solves the first three (a triangle, not flat) and keeps the poses the fourth allows
        flags, use = cv2.SOLVEPNP_AP3P, np.array([line[0], line[-1], off, line[1]])
    else:
        return []
    try:
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(local[use], pts2[use], K, None, flags=flags)
    except cv2.error:
        return []
    out = []
    for i in range(n):
        r, t = rvecs[i].ravel(), tvecs[i].ravel()
        if np.isfinite(r).all() and np.isfinite(t).all():
            R = cv2.Rodrigues(r)[0] @ R_pl   # camera <- plane <- object
            out.append((R, t - R @ c))
    if not out:
        return []
    err = _residuals_batch(pts3, pts2, K, np.stack([R for R, _ in out]), np.stack([t for _, t in out]))[0]
    rms = np.sqrt(np.mean(err**2, axis=1))
    return sorted(((R, t, float(e)) for (R, t), e in zip(out, rms)), key=lambda s: s[2])


def choose_planar(solutions: list[tuple[np.ndarray, np.ndarray, float]], front: np.ndarray,
                  tie_px: float, prefer: Pose | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """One of a plane's poses (R, t, RMS px): those that put any of ``front`` [m x 3] (object
    points that must lie ahead of the camera) behind it are out; of the rest the lowest error, but
    when the best two are within ``tie_px`` (the plane's two-fold ambiguity: a distant or frontal
    view fits both about equally) the one nearer ``prefer`` (the previous pose) in rotation."""
    ok = [(R, t, e) for R, t, e in solutions if ((front @ R.T + t)[:, 2] > 0).all()]
    if not ok:
        return None
    best = ok[0]
    if prefer is not None and len(ok) > 1 and ok[1][2] - ok[0][2] < tie_px:
        best = min(ok[:2], key=lambda s: rotation_deg(s[0], prefer.R))
    return best[0], best[1]


@lru_cache(maxsize=64)
def _samples(n: int, iterations: int) -> tuple[np.ndarray, ...]:
    """The planar RANSAC's 4-point samples of n points: every one when there are at most
    ``iterations``, else that many drawn from a fixed seed (the same peaks give the same pose)."""
    if comb(n, 4) <= iterations:
        return tuple(np.array(c) for c in combinations(range(n), 4))
    rng = np.random.default_rng(0)
    return tuple(rng.choice(n, 4, replace=False) for _ in range(iterations))


def _planar_ransac(pts3: np.ndarray, pts2: np.ndarray, K: np.ndarray, thr: float, tie_px: float,
                   front: np.ndarray, prefer: Pose | None, iterations: int, min_inliers: int,
                   memo: dict | None = None):
    """The plane's poses from all points, then (unless one of them has every point as an inlier)
    from 4-point samples (every one when there are at most ``iterations``, else that many at
    random); the pose with the most inliers (then the least truncated error) is refitted on its
    inliers and one of the refit's poses chosen (``choose_planar``). Returns (R, t, inlier
    indices) or None. ``memo``: the samples' poses by their points, shared by calls on the same
    points under other labellings (``pose_from_pairs`` tries a pair's two peaks both ways)."""
    n = len(pts3)
    plane, tol = plane_frame(pts3)
    best_inl, best_key = None, None

    def consider(poses) -> None:
        """Keep the first of ``poses`` (R, t, rms) with the most inliers, then the least truncated error."""
        nonlocal best_inl, best_key
        if not poses:
            return
        r, z = _residuals_batch(pts3, pts2, K, np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses]))
        inl = (r < thr) & (z > 0)
        counts, err = inl.sum(1), np.minimum(r, thr).sum(1)
        for k in range(len(poses)):
            key = (int(counts[k]), -float(err[k]))
            if best_key is None or key > best_key:
                best_inl, best_key = inl[k], key

    consider(_planar_poses(pts3, pts2, K, plane, tol))   # without outliers that is the answer
    if best_key is None or best_key[0] < n:
        for idx in _samples(n, iterations):
            p3, p2 = pts3[idx], pts2[idx]
            key = None if memo is None else (p3.tobytes(), p2.tobytes())
            poses = memo.get(key) if memo is not None else None
            if poses is None:
                poses = _planar_poses(p3, p2, K, plane, tol)
                if memo is not None:
                    memo[key] = poses
            consider(poses)
            if best_key is not None and best_key[0] == n:
                break
    if best_inl is None or best_inl.sum() < min_inliers:
        return None
    inl = np.flatnonzero(best_inl)
    chosen = choose_planar(_planar_poses(pts3[inl], pts2[inl], K, plane, tol), front, tie_px, prefer)
    if chosen is None:
        return None
    return chosen[0], chosen[1], inl


def solve_pnp_ransac(pts3: np.ndarray, pts2: np.ndarray, K: np.ndarray, threshold_px: float,
                     guess: Pose | None = None, prefer: Pose | None = None, front: np.ndarray | None = None,
                     min_inliers: int = 4, tie_px: float = 1.0,
                     iterations: int = 200, memo: dict | None = None) -> tuple[Pose, np.ndarray] | None:
    """Robust PnP of ``pts3`` [n x 3] (object frame) seen at ``pts2`` [n x 2] (pinhole px, intrinsics
    ``K``), refined by LM on the inliers; returns (T_cam_obj, inlier indices) or None.

    :param threshold_px: inlier threshold, px.
    :param guess: non-planar points: start OpenCV's iterative solver from this pose.
    :param prefer: planar points: of IPPE's two poses, when their errors are within ``tie_px``,
        the one nearer this (the previous pose); ``guess`` serves when it is not given.
    :param front: object points [m x 3] that must be ahead of the camera (default ``pts3``).
    :param memo: planar points: the RANSAC samples' poses, shared between calls (``_planar_ransac``).
    """
    pts3, pts2 = np.asarray(pts3, np.float64), np.asarray(pts2, np.float64)
    front = pts3 if front is None else np.asarray(front, np.float64)
    if len(pts3) < max(min_inliers, 4):
        return None
    if is_planar(pts3):
        found = _planar_ransac(pts3, pts2, K, threshold_px, tie_px, front, prefer or guess, iterations, min_inliers,
                               memo)
        if found is None:
            return None
        R, t, inl = found
        rvec, tvec = cv2.Rodrigues(R)[0], t.reshape(3, 1).copy()
    else:
        use_guess = guess is not None
        rvec0 = cv2.Rodrigues(guess.R)[0] if use_guess else None
        tvec0 = guess.t.reshape(3, 1).copy() if use_guess else None
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            pts3, pts2, K, None, rvec=rvec0, tvec=tvec0, useExtrinsicGuess=use_guess, iterationsCount=100,
            reprojectionError=threshold_px, confidence=0.999,
            flags=cv2.SOLVEPNP_ITERATIVE if use_guess else cv2.SOLVEPNP_SQPNP)
        if not ok or inl is None or len(inl) < min_inliers:
            return None
        inl = inl.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(pts3[inl], pts2[inl], K, None, rvec, tvec)
    pose = Pose.from_rotvec(rvec.ravel(), tvec.ravel())
    if not np.isfinite(pose.t).all() or (pose.apply(front)[:, 2] <= 0).any():
        return None
    return pose, inl


def solve_pnp(pts3: np.ndarray, pts2: np.ndarray, K: np.ndarray, flags: int = cv2.SOLVEPNP_EPNP) -> Pose | None:
    """PnP on all the points (no outliers expected): the plane's lowest-error pose when they are
    coplanar (``_planar_poses``), else ``cv2.solvePnP`` with ``flags``. None when it fails."""
    pts3, pts2 = np.asarray(pts3, np.float64), np.asarray(pts2, np.float64)
    if len(pts3) >= 4 and is_planar(pts3):
        plane, tol = plane_frame(pts3)
        chosen = choose_planar(_planar_poses(pts3, pts2, K, plane, tol), pts3, 0.0)
        return None if chosen is None else Pose(chosen[0], chosen[1])
    found, rvec, tvec = cv2.solvePnP(pts3, pts2, K, None, flags=flags)
    if not found or not np.isfinite(tvec).all():
        return None
    return Pose.from_rotvec(rvec.ravel(), tvec.ravel())


def other_tilts(camera: Camera, obj: ObjectModel, pose: Pose) -> list[Pose]:
    """The plane's other IPPE pose for the keypoints where ``pose`` projects them."""
    uv = project(camera, pose, obj.keypoints)
    out = []
    for R, t, _ in _planar_poses(obj.keypoints, uv, camera.K, *plane_frame(obj.keypoints)):
        if rotation_deg(R, pose.R) > 2.0:
            out.append(Pose(R, t))
    return out
