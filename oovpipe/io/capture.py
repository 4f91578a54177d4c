"""Frames from a camera index, a video file or an image folder (with a calibration file).

Each yields the frames undistorted with a pinhole camera (``oovpipe.io.undistort``), as every
stage expects; ``undistort=False`` gives the raw images with the calibration, which is what
``record`` writes (a recording keeps the raw frames and the coefficients).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.frame import Frame
from oovpipe.geometry import Camera
from oovpipe.io.undistort import undistort_frames

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".pnm")


def _pnm_maxval(path: Path) -> int | None:
    """The maxval of a binary PGM/PPM header (P5/P6), or None for any other file."""
    try:
        with open(path, "rb") as f:
            head = f.read(512)
    except OSError:
        return None
    if head[:2] not in (b"P5", b"P6"):
        return None
    tokens = [t for line in head.split(b"\n") for t in line.split(b"#")[0].split()]
    try:
        return int(tokens[3])
    except (IndexError, ValueError):
        return None


def read_image(path: Path) -> np.ndarray | None:
    """An image file as [H x W x 3] uint8 RGB (gray repeated), or None when OpenCV cannot read it.
    16-bit images are scaled to 8 bits by their full range: a PGM/PPM's header maxval (a 12-bit
    sensor writes 4095), 65535 otherwise, so that a 16-bit frame looks as its 8-bit twin would."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        return None
    if img.dtype == np.uint16:
        top = _pnm_maxval(path) or 65535
        img = np.clip(img.astype(np.float32) * (255.0 / top) + 0.5, 0, 255).astype(np.uint8)
    elif img.dtype != np.uint8:
        return None
    if img.ndim == 2:
        return np.repeat(img[..., None], 3, axis=2)
    if img.shape[2] == 4:
        img = img[..., :3]
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) of an image file or of a folder's first image, for a calibration that gives
    none; None when ``path`` is neither (the caller's own check names it)."""
    path = Path(path)
    if not path.is_file() and not path.is_dir():
        return None
    first = path if path.is_file() else image_files(path)[0]
    rgb = read_image(first)
    if rgb is None:
        raise UserError(f"{first}: cannot read image; remove it from the folder or replace it")
    return rgb.shape[1], rgb.shape[0]


def _fit(rgb: np.ndarray, camera: Camera, where: str) -> np.ndarray:
    h, w = rgb.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise UserError(f"{where}: image is {w}x{h} but the calibration is {camera.width}x{camera.height}; "
                        "pass the calibration of this camera at this image size")
    return rgb


def video_frames(source: int | str, camera: Camera, max_frames: int | None = None,
                 undistort: bool = True) -> Iterator[Frame]:
    """A camera index or a video file; timestamps from the wall clock (camera) or the file's rate.
    The source is opened here, before the first frame is asked for, so that one that does not
    open is an error before any output is started."""
    frames = _video_frames(_open(source), source, camera, max_frames)
    return undistort_frames(frames) if undistort else frames


def _open(source: int | str) -> cv2.VideoCapture:
    what = f"camera {source}" if isinstance(source, int) else str(source)
    if isinstance(source, str) and not Path(source).is_file():
        raise UserError(f"{what}: no such video file; check the path")
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)   # OpenCV warns per backend it tries
    try:
        cap = cv2.VideoCapture(source)
    finally:
        cv2.utils.logging.setLogLevel(level)
    if not cap.isOpened():
        raise UserError(f"{what}: cannot open camera or video; check the index or the file")
    return cap


def _video_frames(cap: cv2.VideoCapture, source: int | str, camera: Camera, max_frames: int | None) -> Iterator[Frame]:
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    live = isinstance(source, int)
    t0 = time.time_ns()
    i = 0
    try:
        while max_frames is None or i < max_frames:
            ok, bgr = cap.read()
            if not ok:
                break
            ns = time.time_ns() if live else t0 + int(i * 1e9 / fps)
            yield Frame(i, ns, _fit(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), camera, str(source)), camera)
            i += 1
    finally:
        cap.release()


def image_files(folder: Path) -> list[Path]:
    """The images in ``folder`` (by extension), sorted by name; a ``UserError`` when there are none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"{folder}: no such folder; give a folder of images")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTS)
    if not files:
        raise UserError(f"{folder}: no images in this folder ({', '.join(IMAGE_EXTS)}); give the folder that holds them")
    return files


def folder_frames(folder: Path, camera: Camera, fps: float = 30.0, max_frames: int | None = None,
                  undistort: bool = True) -> Iterator[Frame]:
    """The images of ``folder`` in name order, ``fps`` apart, or at the stamps their names are
    (``1305031102.175304.png``: seconds, as TUM's datasets name frames). The folder is checked
    here, before the first frame is asked for."""
    files = image_files(folder)[:max_frames]
    frames = _folder_frames(files, camera, fps)
    return undistort_frames(frames) if undistort else frames


def _folder_frames(files: list[Path], camera: Camera, fps: float) -> Iterator[Frame]:
    from oovpipe.io.poses import stamps_from_names

    t0 = time.time_ns()
    stamps = stamps_from_names(files) or [t0 + int(i * 1e9 / fps) for i in range(len(files))]
    for i, (p, ns) in enumerate(zip(files, stamps)):
        rgb = read_image(p)
        if rgb is None:
            raise UserError(f"{p}: cannot read image; remove it from the folder or replace it")
        yield Frame(i, ns, _fit(rgb, camera, str(p)), camera)
