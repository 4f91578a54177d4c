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

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, rotation_deg
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.heatmaps.peaks import find_peaks
from oovpipe.objects import ObjectModel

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


def pose_from_pairs(heat: Heatmaps, camera: Camera, obj: ObjectModel, min_confidence: float, solve) -> Pose | None:
    """The pose (up to the symmetry) from symmetrized maps: a pair's two peaks belong to its two
    keypoints one way or the other; of every way for every pair, the pose (``solve(pts3, pts2)``)
    whose projections the maps hold best."""
    perm = obj.symmetry
    n = len(perm)
    pairs = [(i, perm[i]) for i in range(n) if perm[i] > i]
    singles = [i for i in range(n) if perm[i] == i]
    peaks = {}
    for i, j in pairs:
        p, v = _two_peaks(heat.maps[i])
        peaks[(i, j)] = (heat.to_frame(p), v)
    single_p, single_v = heat.peaks()
    best, best_score = None, -np.inf
    for ways in itertools.product((0, 1), repeat=len(pairs)):
        pts3, pts2 = [], []
        for i in singles:
            if single_v[i] >= min_confidence:
                pts3.append(obj.keypoints[i])
                pts2.append(single_p[i])
        for (i, j), w in zip(pairs, ways):
            p, v = peaks[(i, j)]
            for k, point in ((0, i if w == 0 else j), (1, j if w == 0 else i)):
                if v[k] >= min_confidence:
                    pts3.append(obj.keypoints[point])
                    pts2.append(p[k])
        if len(pts3) < 4:
            continue
        pose = solve(np.array(pts3), np.array(pts2))
        if pose is None:
            continue
        score = heat.score_at(camera, pose, obj.keypoints)
        if score > best_score:
            best, best_score = pose, score
    return best


def _render_gray(obj: ObjectModel, camera: Camera, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    from oovpipe.synth.render import RenderConfig, rasterise, shade

    face, uv, _ = rasterise(obj.mesh, camera, pose)
    flat = RenderConfig(ambient=(1.0, 1.0), diffuse=(0.0, 0.0), tint=0.0, noise_std=(0.0, 0.0), blur_prob=0.0)
    rgb = shade(obj.mesh, pose, face, uv, np.zeros((camera.height, camera.width, 3), np.uint8),
                np.random.default_rng(0), flat)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32), (face >= 0)


MATCH_SIDE = 320   # appearance_match compares at most this many pixels along the longer side


def _shrink(width: int, height: int) -> tuple[np.ndarray, int, int]:
    """The 3x3 pixel map (pixel centres kept) that fits ``width`` x ``height`` into ``MATCH_SIDE``, and the new size."""
    f = min(1.0, MATCH_SIDE / max(width, height))
    w, h = max(1, round(width * f)), max(1, round(height * f))
    fx, fy = w / width, h / height
    return np.array([[fx, 0, (fx - 1) / 2], [0, fy, (fy - 1) / 2], [0, 0, 1.0]]), w, h


def appearance_match(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose, A: np.ndarray | None = None) -> float:
    """Normalised cross-correlation of the image's gray values with the object rendered at ``pose``
    (flat light) over the object's pixels; ``A``: the image is this affine crop of ``camera``'s view.
    Both at most ``MATCH_SIDE`` px wide: rendering is the cost, and the pattern's squares stay several
    pixels across."""
    Sc, cw, ch = _shrink(camera.width, camera.height)
    ref, mask = _render_gray(obj, Camera(Sc @ camera.K, cw, ch), pose)
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32) if image.ndim == 3 else image.astype(np.float32)
    Si, w, h = _shrink(gray.shape[1], gray.shape[0])
    if (w, h) != gray.shape[::-1]:
        gray = cv2.resize(gray, (w, h), interpolation=cv2.INTER_AREA)
    if A is not None or (w, h) != (cw, ch):
        # small camera px -> full camera px -> (A) image px -> small image px
        M = Si @ (np.vstack([A, [0, 0, 1]]) if A is not None else np.eye(3)) @ np.linalg.inv(Sc)
        ref = cv2.warpAffine(ref, M[:2], (w, h), flags=cv2.INTER_LINEAR)
        mask = cv2.warpAffine(mask.astype(np.uint8), M[:2], (w, h), flags=cv2.INTER_NEAREST) > 0
    if mask.sum() < 16:
        return 0.0
    a, b = gray[mask] - gray[mask].mean(), ref[mask] - ref[mask].mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else 0.0


def resolve_twin(image: np.ndarray, camera: Camera, obj: ObjectModel, pose: Pose, A: np.ndarray | None = None) -> Pose:
    """``pose`` or its twin, whichever the image looks more like; ``pose`` without a symmetry."""
    if obj.symmetry is None or pose is None:
        return pose
    other = twin(pose, obj)
    return other if appearance_match(image, camera, obj, other, A) > appearance_match(image, camera, obj, pose, A) else pose


def nearer(pose: Pose, obj: ObjectModel, ref: Pose) -> Pose:
    """``pose`` or its twin, whichever is nearer ``ref`` in rotation (continuity while tracking)."""
    if obj.symmetry is None:
        return pose
    other = twin(pose, obj)

    return other if rotation_deg(other.R, ref.R) < rotation_deg(pose.R, ref.R) else pose
