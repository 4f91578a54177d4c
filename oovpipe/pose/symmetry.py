"""Objects with a near-symmetry (a chessboard turned by 180 degrees looks the same but for its
colours): a network may place a keypoint where its twin is. The pose stages then read each
keypoint's map together with its twin's (``symmetrized``), find the pose up to the symmetry from
the pairs' peaks (``pose_from_pairs``), and tell the pose from its twin by the object's
appearance in the image (``resolve_twin``: the render that matches the pixels better).

``[keypoints] symmetric = [...]`` in the object's TOML names, for each keypoint, the one it becomes
under the symmetry.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np

from oovpipe.geometry import Camera, Pose, project, rotation_deg
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.heatmaps.peaks import find_peaks
from oovpipe.objects import ObjectModel
from oovpipe.pose.appearance import appearance_scores

NMS_PX = 6   # heatmap px around a pair's first peak that its second peak may not be in


def canonical(kp: np.ndarray, symmetry: tuple[int, ...] | None) -> np.ndarray:
    """The keypoints [n x 2] (image px) relabelled so that the first keypoint with a twin lies left
    of its twin in the image: training labels that the picture decides (the colours that tell a
    board from its turned twin are hard to learn), the twin then told apart by ``resolve_twin``."""
    if symmetry is None:
        return kp
    i = next((k for k, j in enumerate(symmetry) if j != k), None)
    if i is None or not np.isfinite(kp[[i, symmetry[i]], 0]).all() or kp[i, 0] <= kp[symmetry[i], 0]:
        return kp
    return kp[list(symmetry)]


def symmetrized(heat: Heatmaps, obj: ObjectModel) -> Heatmaps:
    """Each map is the maximum of its own and its twin's (the support's too); as given without a symmetry."""
    if obj.symmetry is None:
        return heat
    perm = list(obj.symmetry)
    support = tuple((symmetrized(m, obj), w) for m, w in heat.support)
    return replace(heat, maps=np.maximum(heat.maps, heat.maps[perm]), support=support)


def symmetry_transform(obj: ObjectModel) -> Pose:
    """The rigid motion S of the object frame that takes keypoint i to keypoint ``symmetry[i]`` (Kabsch)."""
    a, b = obj.keypoints, obj.keypoints[list(obj.symmetry)]
    ca, cb = a.mean(0), b.mean(0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1, 1, d]) @ U.T
    return Pose(R, cb - R @ ca)


def is_rigid(obj: ObjectModel) -> bool:
    """Whether ``symmetry_transform`` takes every keypoint onto its twin (within 1e-6 of the object's size)."""
    S = symmetry_transform(obj)
    return bool(np.abs(S.apply(obj.keypoints) - obj.keypoints[list(obj.symmetry)]).max() <= 1e-6 * obj.diameter)


def twin(pose: Pose, obj: ObjectModel) -> Pose:
    """The pose under which keypoint i appears where ``pose`` shows its twin."""
    return pose.compose(symmetry_transform(obj))


def _two_peaks(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two highest separated peaks of one map: positions [2 x 2] heatmap px, values [2]."""
    p1, v1 = find_peaks(m[None])
    y, x = np.ogrid[:m.shape[0], :m.shape[1]]
    far = (x - p1[0, 0]) ** 2 + (y - p1[0, 1]) ** 2 > NMS_PX**2
    p2, v2 = find_peaks((m * far)[None])
    return np.vstack([p1, p2]), np.concatenate([v1, v2])


EXHAUSTIVE_WAYS = 16   # up to this many labellings every one is tried; beyond, the surest pairs' ways only


def pose_from_pairs(heat: Heatmaps, camera: Camera, obj: ObjectModel, min_confidence: float, solve) -> Pose | None:
    """The pose (up to the symmetry) from symmetrized maps: a pair's two peaks belong to its two
    keypoints one way or the other; of the ways tried, the pose (``solve(pts3, pts2)``) whose
    projections the maps hold best. With few pairs every way of every pair is tried; with many
    (2^pairs past ``EXHAUSTIVE_WAYS``) every way of the surest pairs, each pose then labelling the
    other pairs by its own projections and solved again on all of them."""
    perm = obj.symmetry
    n = len(perm)
    pairs = [(i, perm[i]) for i in range(n) if perm[i] > i]
    singles = [i for i in range(n) if perm[i] == i]
    peaks = {}
    for i, j in pairs:
        p, v = _two_peaks(heat.maps[i])
        peaks[(i, j)] = (heat.to_frame(p), v)
    single_p, single_v = heat.peaks()
    # every pair swapped gives the twin of the unswapped fit, which the maps hold alike: where the
    # symmetry is a rigid motion of the keypoints, the first pair is tried one way only
    rigid = is_rigid(obj)
    k = len(pairs)
    while k > 0 and 2 ** (k - rigid) > EXHAUSTIVE_WAYS:
        k -= 1
    if k < len(pairs):   # the surest pairs (their weaker peak the strongest) decide the ways
        pairs = sorted(pairs, key=lambda ij: -peaks[ij][1].min())
    sure, rest = pairs[:k], pairs[k:]

    def points(labelled):
        pts3 = [obj.keypoints[i] for i in singles if single_v[i] >= min_confidence]
        pts2 = [single_p[i] for i in singles if single_v[i] >= min_confidence]
        for (i, j), w in labelled:
            p, v = peaks[(i, j)]
            for q, point in ((0, i if w == 0 else j), (1, j if w == 0 else i)):
                if v[q] >= min_confidence:
                    pts3.append(obj.keypoints[point])
                    pts2.append(p[q])
        return np.array(pts3), np.array(pts2)

    best, best_score = None, -np.inf
    choices = [(0,) if rigid else (0, 1)] + [(0, 1)] * (len(sure) - 1) if sure else []
    for ways in itertools.product(*choices):
        pts3, pts2 = points(zip(sure, ways))
        if len(pts3) < 4:
            continue
        pose = solve(pts3, pts2)
        if pose is not None and rest:   # the other pairs' ways by where this pose puts their keypoints
            uv = project(camera, pose, obj.keypoints)
            whole = solve(*points(list(zip(sure, ways)) + [(ij, _way(peaks[ij][0], uv[list(ij)])) for ij in rest]))
            pose = pose if whole is None else whole
        if pose is None:
            continue
        score = heat.score_at(camera, pose, obj.keypoints)
        if score > best_score:
            best, best_score = pose, score
    return best


def _way(p: np.ndarray, q: np.ndarray) -> int:
    """0 when a pair's two peaks ``p`` [2 x 2] (frame px) lie nearer its keypoints i, j's
    projections ``q`` [2 x 2] than j, i's; else 1."""
    return int(np.linalg.norm(p - q[::-1], axis=1).sum() < np.linalg.norm(p - q, axis=1).sum())


def resolve_twin(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose, A: np.ndarray | None = None) -> Pose:
    """``pose`` or its twin, whichever the image looks more like; ``pose`` without a symmetry."""
    if obj.symmetry is None or pose is None:
        return pose
    other = twin(pose, obj)
    mine, its = appearance_scores(image, camera, obj, [pose, other], A)
    return other if its > mine else pose


def nearer(pose: Pose, obj: ObjectModel, ref: Pose) -> Pose:
    """``pose`` or its twin, whichever is nearer ``ref`` in rotation (continuity while tracking)."""
    if obj.symmetry is None:
        return pose
    other = twin(pose, obj)

    return other if rotation_deg(other.R, ref.R) < rotation_deg(pose.R, ref.R) else pose
