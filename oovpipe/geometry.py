"""Cameras, poses, projection and the paper's label scaling.

Conventions (OpenCV): x right, y down, z forward. ``Pose`` is ``T_cam_obj``: it maps object
points into the camera frame, ``p_cam = R @ p_obj + t``. Quaternions are stored **xyzw**
(scipy's and Foxglove's order). Pixel coordinates put the centre of pixel (0, 0) at (0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class Camera:
    """Pinhole camera. ``K``: [3 x 3]; ``distortion``: OpenCV coefficients (4, 5, 8, 12 or 14) or
    None. Only a raw calibration carries coefficients; the frames a source yields are undistorted
    to the same K with ``distortion`` None (``oovpipe.io.undistort``)."""

    K: np.ndarray
    width: int
    height: int
    distortion: np.ndarray | None = None

    @staticmethod
    def from_fov(width: int, height: int, hfov_deg: float = 60.0) -> Camera:
        f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2)
        K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]], dtype=np.float64)
        return Camera(K, width, height)


@dataclass(frozen=True)
class Pose:
    """Rigid transform ``T_cam_obj``. ``R``: [3 x 3], ``t``: [3] (metres)."""

    R: np.ndarray
    t: np.ndarray

    @staticmethod
    def identity() -> Pose:
        return Pose(np.eye(3), np.zeros(3))

    @staticmethod
    def from_quat(q_xyzw: np.ndarray, t: np.ndarray) -> Pose:
        return Pose(quat_to_matrix(np.asarray(q_xyzw, float)), np.asarray(t, float))

    @staticmethod
    def from_rotvec(rvec: np.ndarray, t: np.ndarray) -> Pose:
        return Pose(quat_to_matrix(quat_from_rotvec(np.asarray(rvec, float).reshape(3))),
                    np.asarray(t, float).reshape(3))

    @staticmethod
    def look_at(eye_obj: np.ndarray, target_obj: np.ndarray, up_obj=(0.0, 0.0, 1.0)) -> Pose:
        """Camera at ``eye_obj`` (object frame) looking at ``target_obj``; image y points down."""
        eye, target = np.asarray(eye_obj, float), np.asarray(target_obj, float)
        z = target - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, np.asarray(up_obj, float))
        if np.linalg.norm(x) < 1e-9:
            x = np.cross(z, [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.stack([x, y, z])  # rows: camera axes expressed in the object frame
        return Pose(R, -R @ eye)

    def quat(self) -> np.ndarray:
        """Rotation as a unit quaternion, xyzw, with w >= 0."""
        q = quat_from_matrix(self.R)
        return q if q[3] >= 0 else -q

    def rotvec(self) -> np.ndarray:
        return Rotation.from_matrix(self.R).as_rotvec()

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.t
        return T

    def compose(self, other: Pose) -> Pose:
        """``self @ other``: apply ``other`` first."""
        return Pose(self.R @ other.R, self.R @ other.t + self.t)

    def inverse(self) -> Pose:
        return Pose(self.R.T, -self.R.T @ self.t)

    def apply(self, pts: np.ndarray) -> np.ndarray:
        """[n x 3] object points -> [n x 3] camera points."""
        return pts @ self.R.T + self.t

    def camera_centre(self) -> np.ndarray:
        """Camera position in the object frame."""
        return -self.R.T @ self.t


def project(camera: Camera, pose: Pose, pts_obj: np.ndarray) -> np.ndarray:
    """Pinhole projection, [n x 3] -> [n x 2]: ``camera.distortion`` is not applied, because the
    sources undistort every frame and hand on a pinhole camera (``oovpipe.io.undistort``)."""
    pc = pose.apply(pts_obj)
    z = np.maximum(pc[:, 2:3], 1e-6)
    uv = pc[:, :2] / z
    return uv @ camera.K[:2, :2].T + camera.K[:2, 2]


def project_ahead(camera: Camera, pose: Pose, pts_obj: np.ndarray) -> np.ndarray:
    """``project``, with NaN for a point behind the camera (out of the frame, for ``in_image``)."""
    pc = pose.apply(pts_obj)
    uv = pc[:, :2] / np.maximum(pc[:, 2:3], 1e-6) @ camera.K[:2, :2].T + camera.K[:2, 2]
    return np.where(pc[:, 2:3] > 0, uv, np.nan)


def rays_batch(R: np.ndarray, t: np.ndarray, pts_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points of P poses on the normalised image plane: (X/Z, Y/Z, Z), each [P x n], for
    R [P x 3 x 3], t [P x 3], pts [n x 3] (the depth kept away from 0)."""
    P, n = len(R), len(pts_obj)
    # one [3P x 3] @ [3 x n] product instead of P small ones: rows x, y, z of every pose's points
    pc = (R.reshape(3 * P, 3) @ pts_obj.T).reshape(P, 3, n) + t[:, :, None]
    iz = 1.0 / np.maximum(pc[:, 2], 1e-6)
    return pc[:, 0] * iz, pc[:, 1] * iz, pc[:, 2]


def project_batch(K: np.ndarray, R: np.ndarray, t: np.ndarray, pts_obj: np.ndarray,
                  return_depth: bool = False):
    """Vectorised projection of P poses. R: [P x 3 x 3], t: [P x 3], pts: [n x 3] -> [P x n x 2]
    (and the camera-frame depths [P x n] with ``return_depth``)."""
    x, y, z = rays_batch(R, t, pts_obj)
    uv = np.empty(x.shape + (2,))
    uv[..., 0] = K[0, 0] * x + K[0, 1] * y + K[0, 2]
    uv[..., 1] = K[1, 1] * y + K[1, 2]
    return (uv, z) if return_depth else uv


# ---- eq. 2 label scaling, between network-input pixels (N x N) and heatmap pixels (M x M) ----

def scale_to_canvas(p_in: np.ndarray, s: float, N: int, M: int) -> np.ndarray:
    """Input px -> heatmap px: eq. 2, p^s = s p + (N - sN)/2, then times M/N.

    Works on pixel *edges* (centre of pixel i at i + 0.5) so that resolutions nest exactly.
    """
    edge = np.asarray(p_in, float) + 0.5
    ps = s * edge + (N - s * N) / 2
    return ps * (M / N) - 0.5


def canvas_to_input(p_h: np.ndarray, s: float, N: int, M: int) -> np.ndarray:
    """Inverse of :func:`scale_to_canvas`."""
    ps = (np.asarray(p_h, float) + 0.5) * (N / M)
    return (ps - (N - s * N) / 2) / s - 0.5


def crop_affine(center: np.ndarray, size: float, N: int, angle_deg: float = 0.0) -> np.ndarray:
    """2x3 affine from frame px to input px: a square of side ``size`` around ``center``,
    rotated by ``angle_deg``, becomes the N x N input."""
    scale = N / size
    A = cv2.getRotationMatrix2D((float(center[0]), float(center[1])), angle_deg, scale)
    A[:, 2] += (N - 1) / 2 - np.asarray(center, float)
    return A


def apply_affine(A: np.ndarray, pts: np.ndarray) -> np.ndarray:
    p = np.asarray(pts, float)
    out = np.empty(p.shape)
    x, y = p[..., 0], p[..., 1]
    out[..., 0] = A[0, 0] * x + A[0, 1] * y + A[0, 2]   # written out: a matmul by 2 x 2 is slow on many points
    out[..., 1] = A[1, 0] * x + A[1, 1] * y + A[1, 2]
    return out


def affine_scale(A: np.ndarray) -> float:
    """How many px the 2x3 affine ``A`` makes of one px (the square root of its area scale)."""
    return float(np.sqrt(abs(np.linalg.det(np.asarray(A, float)[:, :2]))))


def invert_affine(A: np.ndarray) -> np.ndarray:
    return cv2.invertAffineTransform(np.asarray(A, np.float64))


# ---- visibility, errors, averages ----

def visible_fraction(pts2d: np.ndarray, width: int, height: int) -> float:
    """Area of the convex hull of ``pts2d`` inside the image / area of the whole hull (paper)."""
    if in_image(pts2d, width, height).all():  # exact 1 without float32 hull round-off
        return 1.0
    hull = cv2.convexHull(np.asarray(pts2d, np.float32))
    area = cv2.contourArea(hull)
    if area <= 1e-9:
        x, y = np.asarray(pts2d).mean(0)
        return float(0 <= x < width and 0 <= y < height)
    rect = np.array([[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5], [-0.5, height - 0.5]],
                    np.float32)
    inter, _ = cv2.intersectConvexConvex(hull.reshape(-1, 2), rect)
    return float(np.clip(inter / area, 0.0, 1.0))


def in_image(pts2d: np.ndarray, width: int, height: int) -> np.ndarray:
    p = np.asarray(pts2d)
    return (p[:, 0] >= -0.5) & (p[:, 0] < width - 0.5) & (p[:, 1] >= -0.5) & (p[:, 1] < height - 0.5)


@dataclass(frozen=True)
class PoseError:
    rot_deg: float
    trans_m: float
    trans_pct: float  # translation error as % of the true camera distance
    reproj_px: float


TRACKED_ROT_DEG = 5.0     # a pose is tracked (a view's pose succeeds) within both of these limits
TRACKED_TRANS_PCT = 5.0


def rotation_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """The angle of the rotation that takes ``Rb`` to ``Ra`` (deg)."""
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra @ Rb.T) - 1) / 2, -1.0, 1.0))))


def pose_error(est: Pose, gt: Pose, camera: Camera, pts_obj: np.ndarray) -> PoseError:
    rot = rotation_deg(est.R, gt.R)
    dt = float(np.linalg.norm(est.t - gt.t))
    dist = float(np.linalg.norm(gt.t))
    reproj = float(np.linalg.norm(project(camera, est, pts_obj) - project(camera, gt, pts_obj), axis=1).mean())
    return PoseError(float(rot), dt, 100 * dt / max(dist, 1e-9), reproj)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a * b of xyzw quaternions [..., 4] (the rotation b, then a)."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 1] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 2] = aw * bz + ax * by - ay * bx + az * bw
    out[..., 3] = aw * bw - ax * bx - ay * by - az * bz
    return out


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """Rotation vectors [..., 3] -> xyzw quaternions [..., 4]."""
    angle = np.sqrt(np.einsum("...i,...i->...", v, v))[..., None]
    # sin(a/2) / a = sinc(a / 2 pi) / 2, which numpy takes to 1/2 at 0
    return np.concatenate([v * (0.5 * np.sinc(angle / (2 * np.pi))), np.cos(0.5 * angle)], axis=-1)


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """One rotation matrix -> a unit xyzw quaternion (Shepperd's method: from the largest of the
    four squared components, so that no division is by a small number)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    i = int(np.argmax([R[0, 0], R[1, 1], R[2, 2], tr]))
    if i == 3:
        q = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1], 1.0 + tr])
    else:
        j, k = (i + 1) % 3, (i + 2) % 3
        q = np.empty(4)
        q[i] = 1.0 + 2 * R[i, i] - tr
        q[j] = R[j, i] + R[i, j]
        q[k] = R[k, i] + R[i, k]
        q[3] = R[k, j] - R[j, k]
    return q / np.linalg.norm(q)


def rotvec_from_matrix(R: np.ndarray) -> np.ndarray:
    """One rotation matrix -> its rotation vector (rad), without scipy's per-call overhead."""
    cos = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:
        return axis / 2
    if np.pi - angle < 1e-3:   # near a half turn the skew part vanishes
        return Rotation.from_matrix(R).as_rotvec()
    return axis * (angle / (2 * np.sin(angle)))


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """xyzw quaternions [..., 4] (normalised here) -> rotation matrices [..., 3, 3]."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz, xy, xz, yz, xw, yw, zw = x * x, y * y, z * z, x * y, x * z, y * z, x * w, y * w, z * w
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = 1 - 2 * (yy + zz), 2 * (xy - zw), 2 * (xz + yw)
    R[..., 1, 0], R[..., 1, 1], R[..., 1, 2] = 2 * (xy + zw), 1 - 2 * (xx + zz), 2 * (yz - xw)
    R[..., 2, 0], R[..., 2, 1], R[..., 2, 2] = 2 * (xz - yw), 2 * (yz + xw), 1 - 2 * (xx + yy)
    return R


def average_quaternions(q_xyzw: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted quaternion mean (Markley et al. 2007): the principal eigenvector of
    sum_i w_i q_i q_i^T. Sign-invariant. [P x 4] xyzw -> [4] xyzw with w >= 0."""
    q = np.asarray(q_xyzw, float)
    w = np.ones(len(q)) if weights is None else np.asarray(weights, float)
    M = (q * w[:, None]).T @ q
    _, vecs = np.linalg.eigh(M)
    avg = vecs[:, -1]
    return avg if avg[3] >= 0 else -avg
