"""A recording made of one real photo (or one frame of a recording with a pose) by zooming in on
it step by step: every frame is a crop of the undistorted photo turned about the principal point and scaled, which is again a pinhole
camera (K' = [s f, 0, c'; 0, s f, c'], pose R_z T), so the ground truth of every frame is exact
and every pixel is a real camera's."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, project, visible_fraction
from oovpipe.io.mcap_sink import RecordingWriter
from oovpipe.io.photos import LabelledPhoto
from oovpipe.objects import ObjectModel
from oovpipe.synth.sequence import FPS, START_NS


@dataclass(frozen=True)
class ZoomFrame:
    image: np.ndarray
    camera: Camera
    pose: Pose
    visible: float


def _square_pixels(photo: LabelledPhoto, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """The photo resampled to square pixels (fx = fy, no skew) and its K: only then is a turn of
    the image a turn of the camera about its axis."""
    K = camera.K
    f = (K[0, 0] + K[1, 1]) / 2
    if abs(K[0, 0] - K[1, 1]) < 1e-9 * f and abs(K[0, 1]) < 1e-12:
        return photo.image, K
    Kq = np.array([[f, 0, K[0, 2]], [0, f, K[1, 2]], [0, 0, 1.0]])
    H = Kq @ np.linalg.inv(K)
    return cv2.warpPerspective(photo.image, H, (camera.width, camera.height), flags=cv2.INTER_LINEAR), Kq


def _crop(image: np.ndarray, K: np.ndarray, pose: Pose, centre: np.ndarray, scale: float, turn: float,
          size: tuple[int, int]) -> tuple[np.ndarray, Camera, Pose]:
    """The frame of ``size`` showing the photo around ``centre`` (photo px) at ``scale``, turned by
    ``turn`` rad, with its exact pinhole camera and pose."""
    w, h = size
    c, s = np.cos(turn), np.sin(turn)
    R2 = np.array([[c, -s], [s, c]])
    q0 = np.array([(w - 1) / 2, (h - 1) / 2])
    A = np.hstack([scale * R2, (q0 - scale * R2 @ centre)[:, None]])
    img = cv2.warpAffine(image, A, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    f = K[0, 0]
    pp = scale * R2 @ (K[:2, 2] - centre) + q0
    Kn = np.array([[scale * f, 0, pp[0]], [0, scale * f, pp[1]], [0, 0, 1.0]])
    Rz = np.eye(3)
    Rz[:2, :2] = R2
    return img, Camera(Kn, w, h), Pose(Rz @ pose.R, Rz @ pose.t)


def _inside(centre: np.ndarray, scale: float, turn: float, size: tuple[int, int], photo_wh: tuple[int, int]) -> bool:
    """True when the whole turned crop lies on the photo (no invented pixels)."""
    w, h = size
    c, s = np.cos(turn), np.sin(turn)
    R2inv = np.array([[c, s], [-s, c]])
    q0 = np.array([(w - 1) / 2, (h - 1) / 2])
    corners = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], float)
    p = (R2inv @ (corners - q0).T).T / scale + centre
    W, H = photo_wh
    return bool((p[:, 0] >= 0).all() and (p[:, 0] <= W - 1).all() and (p[:, 1] >= 0).all() and (p[:, 1] <= H - 1).all())


def towards_point(obj: ObjectModel, kp: np.ndarray, towards: str | None, rng: np.random.Generator) -> np.ndarray:
    """The photo px an approach zooms towards: ``towards`` ``x,y`` (photo px, undistorted), or a
    keypoint's name (between the keypoints' centroid and it, 0.4-0.9 of the way), or None: a random
    keypoint's."""
    c = kp.mean(0)
    if towards is not None and "," in towards:
        try:
            x, y = (float(v) for v in towards.split(","))
        except ValueError:
            raise UserError(f"--towards {towards!r}: give x,y in pixels or a keypoint name") from None
        return np.array([x, y])
    if towards is not None and towards not in obj.keypoint_names:
        raise UserError(f"--towards {towards!r}: {obj.name} has no such keypoint; give x,y or one of "
                        f"{', '.join(obj.keypoint_names)}")
    u = rng.uniform(0.4, 0.9)   # (drawn before the keypoint: the photo approaches of a seed stay as they were)
    k = int(rng.integers(len(kp))) if towards is None else obj.keypoint_names.index(towards)
    return c + u * (kp[k] - c)


def zoom_frames(photo: LabelledPhoto, camera: Camera, obj: ObjectModel, frames: int = 150, seed: int = 0,
                size: tuple[int, int] | None = None, min_visible: float = 0.25, max_turn_deg: float = 30.0,
                towards: str | None = None) -> list[ZoomFrame]:
    """An approach: from the whole photo, zooming in geometrically towards a point of the object
    (``towards_point``) while turning up to ``max_turn_deg``, until about ``min_visible`` of it is in
    the frame. The crop always lies on the photo. ``photo``: a photo with its pose, or a recording's
    frame (``io.photos.recording_photos``); ``camera``: its pinhole camera."""
    rng = np.random.default_rng(seed)
    image, K = _square_pixels(photo, camera)
    W, H = camera.width, camera.height
    size = size or (W, H)
    base = max(size[0] / W, size[1] / H)
    kp = project(Camera(K, W, H), photo.pose, obj.keypoints)
    centre0 = np.array([(W - 1) / 2, (H - 1) / 2])
    target = towards_point(obj, kp, towards, rng)
    turn_end = np.radians(rng.uniform(-max_turn_deg, max_turn_deg))

    def at(u: float, zoom_end: float):
        z = base * zoom_end**u
        centre = centre0 + u * (target - centre0)
        turn = u * turn_end
        for _ in range(60):  # slide the centre back towards the photo's until the crop lies on it
            if _inside(centre, z, turn, size, (W, H)):
                break
            centre = centre + 0.1 * (centre0 - centre)
        return centre, z, turn

    def last_visible(zoom_end: float) -> float:
        centre, z, turn = at(1.0, zoom_end)
        _, cam, pose = _crop(image, K, photo.pose, centre, z, turn, size)
        return visible_fraction(project(cam, pose, obj.keypoints), *size)

    # bisect the final zoom for the final visible fraction; a small object (the cube across ~70 px
    # of a frame) needs more than a photo-filling one
    extent = max(float(np.ptp(kp, axis=0).max()), 1.0)
    lo, hi = 1.0, max(12.0, 4.0 * max(W, H) / extent)
    for _ in range(30):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if last_visible(mid) > min_visible else (lo, mid)
    out = []
    for i in range(frames):
        u = i / max(frames - 1, 1)
        centre, z, turn = at(u, hi)
        img, cam, pose = _crop(image, K, photo.pose, centre, z, turn, size)
        out.append(ZoomFrame(img, cam, pose, visible_fraction(project(cam, pose, obj.keypoints), *size)))
    return out


def write_zoom_recording(photo: LabelledPhoto, camera: Camera, obj: ObjectModel, out: Path, frames: int = 150,
                         seed: int = 0, jpeg_quality: int = 90, progress: Callable[[int], None] | None = None,
                         towards: str | None = None) -> list[float]:
    """The approach of ``zoom_frames`` as an MCAP recording with ground truth (each frame with its
    own calibration, written before it); returns the visible fraction of each frame."""
    if frames < 2:
        raise UserError(f"--frames {frames}: give 2 or more")
    params = {"photo": Path(photo.path).name, "frames": frames, "seed": seed}
    if towards is not None:
        params["towards"] = towards
    meta = {"object": obj.name, "generator": "oovpipe zoom", "params": json.dumps(params, sort_keys=True)}
    approach = zoom_frames(photo, camera, obj, frames, seed, towards=towards)   # (bad input fails before the file)
    vis = []
    with RecordingWriter(out, meta, jpeg_quality=jpeg_quality) as w:
        for i, f in enumerate(approach):
            ns = START_NS + i * 1_000_000_000 // FPS
            w.calibration(f.camera, ns)
            w.pose(f.pose, ns)
            w.image(f.image, ns)
            vis.append(f.visible)
            if progress:
                progress(i)
    return vis
