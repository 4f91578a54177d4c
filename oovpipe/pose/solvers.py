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
    """``np.triu_indices(n, 1)``, made once per n."""
    return np.triu_indices(n, 1)


def _on_one_line(local2: np.ndarray, tol: float) -> np.ndarray | None:
    """The indices of the points [n x 2] that lie (within ``tol``) on a line holding all but at
    most one of them, or None: without four points of which no three are collinear a plane's
    homography, and so IPPE, is undetermined. Only lines through two of the first three points
    are tried: at most one point is off such a line, so two of any three lie on it (and the first
    such pair in order is the same as over all pairs)."""
    i, j = _pair_indices(min(len(local2), 3))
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


def _lines_of_four(local2: np.ndarray, tol: float) -> np.ndarray:
    """``_on_one_line`` of many 4-point samples at once, local2 [S x 4 x 2]: [S x 4] bool, the
    points on the first pair's line that holds three or four of them (all False: none does)."""
    i, j = _pair_indices(4)
    d = local2[:, j] - local2[:, i]                                  # [S x 6 x 2]
    norm = np.hypot(d[..., 0], d[..., 1])
    rel = local2[:, None, :, :] - local2[:, i][:, :, None, :]        # [S x 6 x 4 x 2]
    dist = np.abs(d[..., None, 0] * rel[..., 1] - d[..., None, 1] * rel[..., 0]) / np.maximum(norm, 1e-12)[..., None]
    on = (dist <= tol) & (norm > tol)[..., None]
    full = on.sum(2) >= 3                                            # [S x 6]
    first = np.argmax(full, axis=1)
    return on[np.arange(len(local2)), first] & full.any(1)[:, None]


def _rotations(rvecs: np.ndarray) -> np.ndarray:
    """Rotation matrices [m x 3 x 3] of rotation vectors [m x 3] (Rodrigues' formula)."""
    theta = np.linalg.norm(rvecs, axis=1)
    k = rvecs / np.maximum(theta, 1e-300)[:, None]
    Kx = np.zeros((len(rvecs), 3, 3))
    Kx[:, 0, 1], Kx[:, 0, 2], Kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    Kx -= Kx.transpose(0, 2, 1)
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    return np.eye(3) + s * Kx + (1 - c) * (Kx @ Kx)


def _ippe_batch(local2: np.ndarray, pts2: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """IPPE (Collins & Bartoli 2014) on many 4-point samples at once, as OpenCV's ``SOLVEPNP_IPPE``
    solves one: plane points local2 [S x 4 x 2] (z = 0, no three on a line) seen at pts2 [S x 4 x 2]
    px. Returns the two poses of each, R [S x 2 x 3 x 3] and t [S x 2 x 3] (plane frame -> camera);
    NaN where a sample has none. Four points fix the homography, whose Jacobian at the points'
    centroid gives the two rotations; each translation is then the least-squares one."""
    S = len(local2)
    Kinv = np.linalg.inv(K)
    uv = pts2 @ Kinv[:2, :2].T + Kinv[:2, 2]                        # normalised image coordinates
    m = local2.mean(1, keepdims=True)
    x, y = (local2 - m)[..., 0], (local2 - m)[..., 1]
    u, v = uv[..., 0], uv[..., 1]
    z, o = np.zeros_like(x), np.ones_like(x)
    A = np.concatenate([np.stack([x, y, o, z, z, z, -u * x, -u * y], -1),
                        np.stack([z, z, z, x, y, o, -v * x, -v * y], -1)], 1)   # [S x 8 x 8], h22 = 1
    fine = np.abs(np.linalg.det(A)) > 1e-300
    A[~fine] = np.eye(8)
    h = np.linalg.solve(A, np.concatenate([u, v], 1)[..., None])[..., 0]
    H = np.concatenate([h, np.ones((S, 1))], 1).reshape(S, 3, 3)
    p, q = H[:, 0, 2], H[:, 1, 2]                                   # the centroid's image
    J = np.stack([np.stack([H[:, 0, 0] - H[:, 2, 0] * p, H[:, 0, 1] - H[:, 2, 1] * p], -1),
                  np.stack([H[:, 1, 0] - H[:, 2, 0] * q, H[:, 1, 1] - H[:, 2, 1] * q], -1)], 1)
    # Rv: a rotation that takes the z axis onto the centroid's ray
    ray = np.stack([p, q, np.ones(S)], -1)
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    ax, ay, d = ray[:, 0], ray[:, 1], 1.0 / (1.0 + ray[:, 2])
    Rv = np.stack([np.stack([1 - ax * ax * d, -ax * ay * d, ax], -1),
                   np.stack([-ax * ay * d, 1 - ay * ay * d, ay], -1),
                   np.stack([-ax, -ay, 1 - (ax * ax + ay * ay) * d], -1)], 1)
    B = Rv[:, :2, :2] - np.stack([p, q], -1)[:, :, None] * Rv[:, 2:3, :2]
    with np.errstate(invalid="ignore", divide="ignore"):
        Am = np.linalg.solve(np.where(fine[:, None, None], B, np.eye(2)), J)
        ata = Am @ Am.transpose(0, 2, 1)
        gamma = np.sqrt(0.5 * (ata[:, 0, 0] + ata[:, 1, 1]
                               + np.sqrt((ata[:, 0, 0] - ata[:, 1, 1]) ** 2 + 4 * ata[:, 0, 1] ** 2)))
        rt = Am / gamma[:, None, None]                              # the rotations' top-left 2 x 2
        b0 = np.sqrt(1 - rt[:, 0, 0] ** 2 - rt[:, 1, 0] ** 2)
        b1 = np.sqrt(1 - rt[:, 0, 1] ** 2 - rt[:, 1, 1] ** 2)
    b1 = np.where(-rt[:, 0, 0] * rt[:, 0, 1] - rt[:, 1, 0] * rt[:, 1, 1] < 0, -b1, b1)
    R = np.empty((S, 2, 3, 3))
    t = np.empty((S, 2, 3))
    X = np.concatenate([local2 - m, np.zeros((S, 4, 1))], 2)
    M = np.zeros((S, 8, 3))                                         # t_x - u t_z = u P_z - P_x, and for y
    M[:, :4, 0], M[:, :4, 2], M[:, 4:, 1], M[:, 4:, 2] = 1, -u, 1, -v
    Mt = M.transpose(0, 2, 1)
    for k, sign in enumerate((1.0, -1.0)):
        c0 = np.stack([rt[:, 0, 0], rt[:, 1, 0], sign * b0], -1)
        c1 = np.stack([rt[:, 0, 1], rt[:, 1, 1], sign * b1], -1)
        R[:, k] = Rv @ np.stack([c0, c1, np.cross(c0, c1)], -1)
        P = X @ R[:, k].transpose(0, 2, 1)
        rhs = np.concatenate([u * P[..., 2] - P[..., 0], v * P[..., 2] - P[..., 1]], 1)
        with np.errstate(invalid="ignore"):
            tc = np.linalg.solve(Mt @ M, Mt @ rhs[..., None])[..., 0]
        t[:, k] = tc - (R[:, k, :, :2] @ m[:, 0, :, None])[..., 0]   # from the centroid back to the plane's origin
    R[~fine], t[~fine] = np.nan, np.nan
    return R, t


def _sample_poses(pts3: np.ndarray, pts2: np.ndarray, K: np.ndarray, plane: tuple[np.ndarray, np.ndarray],
                  tol: float, samples: tuple[np.ndarray, ...], memo: dict | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``_planar_poses`` of every 4-point sample: R [m x 3 x 3], t [m x 3] and the sample each
    came from [m], a sample's poses best first. The samples' flatness, IPPE's poses, rotations and
    errors are computed in batches; OpenCV runs only on the samples with three points on a line
    (P3P); ``memo``: the samples' poses by their points (object frame), shared between calls."""
    R_pl, c = plane
    local = (pts3 - c) @ R_pl.T
    local[:, 2] = 0.0
    idx = np.stack(samples)                                          # [S x 4]
    keys = [(pts3[ids].tobytes(), pts2[ids].tobytes()) for ids in idx] if memo is not None else None
    todo = np.array([keys is None or key not in memo for key in (keys or [None] * len(idx))])
    lines = _lines_of_four(local[idx, :2], tol)
    on_line = lines.sum(1)
    flat = np.flatnonzero(todo & (on_line == 0))
    Ri, ti = _ippe_batch(local[idx[flat], :2], pts2[idx[flat]], K)
    Rs, ts, of = [Ri.reshape(-1, 3, 3)], [ti.reshape(-1, 3)], [np.repeat(flat, 2)]
    rv, tv, of3 = [], [], []
    for k in np.flatnonzero(todo & (on_line == 3)):
        on = np.flatnonzero(lines[k])
        off = next(m for m in range(4) if m not in on)
        # OpenCV solves the first three (a triangle, not flat) and keeps the poses the fourth allows
        use = idx[k][[on[0], on[-1], off, on[1]]]
        try:
            got, rvecs, tvecs, _ = cv2.solvePnPGeneric(local[use], pts2[use], K, None, flags=cv2.SOLVEPNP_AP3P)
        except cv2.error:
            continue
        for r, t in zip(rvecs[:got], tvecs[:got]):
            rv.append(r.ravel()), tv.append(t.ravel()), of3.append(k)
    rv = np.reshape(rv, (-1, 3))
    Rs.append(_rotations(rv)), ts.append(np.reshape(tv, (-1, 3))), of.append(np.array(of3, int))
    R, t, of = np.concatenate(Rs), np.concatenate(ts), np.concatenate(of)
    fine = np.isfinite(R).all((1, 2)) & np.isfinite(t).all(1)
    R, t, of = R[fine] @ R_pl, t[fine], of[fine]                     # camera <- plane <- object
    t = t - R @ c
    # best first within a sample: by the RMS on its own points
    own = _residuals_batch_own(pts3[idx[of]], pts2[idx[of]], K, R, t)
    order = np.lexsort((np.sqrt(np.mean(own**2, axis=1)), of))
    R, t, of = R[order], t[order], of[order]
    if memo is None:
        return R, t, of
    for k in np.flatnonzero(todo):   # (a sample without a pose is remembered too)
        memo[keys[k]] = (R[of == k], t[of == k])
    got = [memo[key] for key in keys]
    return (np.concatenate([g[0] for g in got]), np.concatenate([g[1] for g in got]),
            np.concatenate([np.full(len(g[0]), k) for k, g in enumerate(got)]))


def _residuals_batch_own(pts3: np.ndarray, pts2: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Reprojection errors [m x k] of each pose's own points, pts3 [m x k x 3], pts2 [m x k x 2]."""
    pc = pts3 @ R.transpose(0, 2, 1) + t[:, None, :]
    uv = pc[..., :2] / np.maximum(pc[..., 2], 1e-9)[..., None] @ K[:2, :2].T + K[:2, 2]
    return np.linalg.norm(uv - pts2, axis=2)


def _planar_ransac(pts3: np.ndarray, pts2: np.ndarray, K: np.ndarray, thr: float, tie_px: float,
                   front: np.ndarray, prefer: Pose | None, iterations: int, min_inliers: int,
                   memo: dict | None = None):
    """The plane's poses from all points, then (unless one of them has every point as an inlier)
    from 4-point samples (every one when there are at most ``iterations``, else that many at
    random); the first pose with the most inliers (then the least truncated error), up to the
    first sample that has every point as an inlier, is refitted on its inliers and one of the
    refit's poses chosen (``choose_planar``). Returns (R, t, inlier indices) or None. The samples'
    poses are scored in one batch; ``memo``: their poses by their points, shared by calls on the
    same points under other labellings (``pose_from_pairs`` tries a pair's two peaks both ways)."""
    n = len(pts3)
    plane, tol = plane_frame(pts3)
    whole = _planar_poses(pts3, pts2, K, plane, tol)   # without outliers that is the answer
    R = np.stack([p[0] for p in whole]) if whole else np.zeros((0, 3, 3))
    t = np.stack([p[1] for p in whole]) if whole else np.zeros((0, 3))
    of = np.full(len(whole), -1)

    def scored(R, t):
        r, z = _residuals_batch(pts3, pts2, K, R, t)
        inl = (r < thr) & (z > 0)
        return inl, inl.sum(1), np.minimum(r, thr).sum(1)

    inl, count, err = scored(R, t)
    if not (count == n).any():
        Rs, ts, ofs = _sample_poses(pts3, pts2, K, plane, tol, _samples(n, iterations), memo)
        inl_s, count_s, err_s = scored(Rs, ts)
        inl, count, err = np.concatenate([inl, inl_s]), np.concatenate([count, count_s]), np.concatenate([err, err_s])
        of = np.concatenate([of, ofs])
        full = np.flatnonzero(count == n)
        if len(full):   # the search stops at the first sample whose pose has every point
            keep = of <= of[full[0]]
            inl, count, err = inl[keep], count[keep], err[keep]
    if len(count) == 0:
        return None
    top = np.flatnonzero(count == count.max())
    best_inl = inl[top[np.argmin(err[top])]]
    if best_inl.sum() < min_inliers:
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
