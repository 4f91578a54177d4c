"""Lens distortion: frames are undistorted once, in the source, and the rest of the pipeline sees a
pinhole ``Camera`` (docs/design.md, "Data flow").

The undistorted image keeps the calibration's K and size (OpenCV's ``newCameraMatrix = K``), so a
pose is the same in either image and every stage keeps its pinhole ``project``. Coefficients are in
OpenCV's order and meaning: (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tau_x, tau_y]]]]).

    u = Undistorter(camera)        # the remap maps, computed once per calibration
    u.camera                       # the pinhole camera of the undistorted image (distortion None)
    u(image)                       # raw [H x W x C] -> undistorted, same size
    undistort_points(camera, px)   # raw px -> undistorted px
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import replace

import cv2
import numpy as np

from oovpipe.frame import Frame
from oovpipe.geometry import Camera

COUNTS = (4, 5, 8, 12, 14)   # the coefficient counts OpenCV takes
# ROS / Foxglove ``distortion_model`` names of OpenCV's pinhole models, by coefficient count; 4
# coefficients are plumb_bob with k3 = 0 (``equidistant`` / ``kannala_brandt`` also hold 4, but
# they are the fisheye model, another lens)
MODEL_NAMES = {5: "plumb_bob", 8: "rational_polynomial"}
FISHEYE_MODELS = ("equidistant", "kannala_brandt", "fisheye", "fisheye62", "fov")
_POINT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-6)  # OpenCV's default: 5 steps, no check


class FisheyeModel(ValueError):
    """A calibration of a fisheye lens: valid, but not one this pinhole pipeline undistorts."""


def check_distortion(D, model: str | None = None) -> np.ndarray | None:
    """The coefficients as a float array, or None for a pinhole lens (none given, or all 0).
    Raises ``ValueError`` (the message says what is wrong) for a count OpenCV does not take,
    non-finite values, or a ``model`` name of a fisheye lens (which this pinhole pipeline does
    not undistort). ``model`` (ROS / Foxglove ``distortion_model``) otherwise only informs: the
    count decides, as in OpenCV."""
    if model and model.lower() in FISHEYE_MODELS:
        raise FisheyeModel(f"distortion_model {model!r} is a fisheye lens model; oovpipe undistorts OpenCV's "
                         f"pinhole models (plumb_bob, rational_polynomial); calibrate with cv2.calibrateCamera")
    if D is None:
        return None
    try:
        D = np.asarray(D, float).ravel()
    except (TypeError, ValueError):
        raise ValueError("the distortion coefficients are not a list of numbers; fix the calibration") from None
    if D.size == 0:
        return None
    if D.size not in COUNTS:
        raise ValueError(f"{D.size} distortion coefficients, but OpenCV's models take 4, 5, 8, 12 or 14 "
                         "(k1, k2, p1, p2[, k3[, k4, k5, k6[, ...]]]); fix the calibration")
    if not np.isfinite(D).all():
        raise ValueError("the distortion coefficients hold non-finite values (nan or inf); recalibrate")
    return D if np.any(D) else None


def model_name(D: np.ndarray | None) -> tuple[str, list[float]]:
    """(ROS / Foxglove ``distortion_model``, coefficients to write) for OpenCV coefficients:
    5 -> plumb_bob, 8 -> rational_polynomial, 4 -> plumb_bob with k3 = 0, none -> ("", []).
    Raises ``ValueError`` for 12 or 14 (OpenCV's thin-prism and tilted models), which neither
    format names."""
    if D is None:
        return "", []
    D = [float(x) for x in np.ravel(D)]
    if len(D) == 4:
        D = D + [0.0]
    if len(D) not in MODEL_NAMES:
        raise ValueError(f"{len(D)} distortion coefficients (OpenCV's thin-prism / tilted model) have no "
                         "distortion_model name in ROS or Foxglove (plumb_bob: 5, rational_polynomial: 8); "
                         "calibrate with 5 or 8 coefficients to record")
    return MODEL_NAMES[len(D)], D


def describe(camera: Camera) -> str:
    """``none`` or ``rational_polynomial [k1, ...]``: what ``inspect`` prints."""
    if camera.distortion is None:
        return "none (pinhole)"
    D = np.ravel(camera.distortion)
    name = MODEL_NAMES.get(len(D), "plumb_bob (k3 = 0)" if len(D) == 4 else f"OpenCV {len(D)}-coefficient")
    return f"{name} [{', '.join(f'{x:.6g}' for x in D)}]"


def pinhole(camera: Camera) -> Camera:
    """The camera of the undistorted image: the same K and size, no distortion."""
    return replace(camera, distortion=None)


class Undistorter:
    """Undistorts the images of one calibration; the maps are computed once, here.

    :param camera: the raw camera (K, size, OpenCV coefficients or None).
    """

    def __init__(self, camera: Camera):
        self.raw = camera
        self.camera = pinhole(camera)
        self._maps = None
        if camera.distortion is not None:
            self._maps = cv2.initUndistortRectifyMap(np.asarray(camera.K, float), np.asarray(camera.distortion, float),
                                                     None, np.asarray(camera.K, float),
                                                     (camera.width, camera.height), cv2.CV_16SC2)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """Raw [H x W x C] (or [H x W]) image -> the undistorted one, same size and dtype. Pixels
        that no raw pixel reaches (outside the lens's field) are black."""
        h, w = image.shape[:2]
        if (w, h) != (self.raw.width, self.raw.height):
            raise ValueError(f"image is {w}x{h} but the calibration is {self.raw.width}x{self.raw.height}")
        if self._maps is None:
            return image
        return cv2.remap(image, *self._maps, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def points(self, px: np.ndarray) -> np.ndarray:
        """Raw px [n x 2] -> undistorted px [n x 2]."""
        return undistort_points(self.raw, px)

    def frame(self, frame: Frame) -> Frame:
        """The frame with its image undistorted and the pinhole camera (index, time, truth kept)."""
        return replace(frame, image=self(frame.image), camera=self.camera, jpeg=None)


def undistort_points(camera: Camera, px: np.ndarray) -> np.ndarray:
    """Raw image px [n x 2] of ``camera`` -> px [n x 2] of its undistorted image (same K),
    iterated to convergence (OpenCV's default of 5 fixed steps is off by pixels towards the
    corners of a strong lens)."""
    p = np.asarray(px, np.float64).reshape(-1, 1, 2)
    if camera.distortion is None or len(p) == 0:
        return p.reshape(-1, 2).copy()
    K = np.asarray(camera.K, float)
    return cv2.undistortPoints(p, K, np.asarray(camera.distortion, float), None, K,
                               criteria=_POINT_CRITERIA).reshape(-1, 2)


def distort_points(camera: Camera, px: np.ndarray) -> np.ndarray:
    """The inverse of ``undistort_points``: px [n x 2] of the undistorted image -> raw px
    (where a lens with ``camera``'s coefficients puts them)."""
    p = np.asarray(px, np.float64).reshape(-1, 2)
    if camera.distortion is None or len(p) == 0:
        return p.copy()
    K = np.asarray(camera.K, float)
    rays = np.column_stack([(p - K[:2, 2]) @ np.linalg.inv(K[:2, :2]).T, np.ones(len(p))])
    out, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, np.asarray(camera.distortion, float))
    return out.reshape(-1, 2)


def _key(camera: Camera) -> tuple:
    return (np.asarray(camera.K, float).tobytes(), np.asarray(camera.distortion, float).tobytes(),
            camera.width, camera.height)


class Undistortion:
    """Frames undistorted, with a pinhole camera; a frame whose camera has no distortion passes as
    it is. One ``Undistorter`` per distinct calibration (a ROS bag repeats its CameraInfo with
    every image)."""

    def __init__(self):
        self._by_camera: dict[tuple, Undistorter] = {}

    def __call__(self, frame: Frame) -> Frame:
        if frame.camera.distortion is None:
            return frame
        key = _key(frame.camera)
        if key not in self._by_camera:
            self._by_camera[key] = Undistorter(frame.camera)
        return self._by_camera[key].frame(frame)


def undistort_frames(frames: Iterable[Frame]) -> Iterator[Frame]:
    """Each frame undistorted (``Undistortion``)."""
    undistorted = Undistortion()
    for f in frames:
        yield undistorted(f)
