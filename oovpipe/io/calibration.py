"""Camera calibration files: OpenCV FileStorage YAML and ROS camera_info YAML."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.geometry import Camera


def load_calibration(path: str | Path) -> Camera:
    """Read ``path`` as OpenCV YAML (``camera_matrix``/``K``, ``distortion_coefficients``/``D``,
    ``image_width``, ``image_height``) or ROS camera_info YAML."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: calibration file not found")
    text = path.read_text(errors="replace")
    if text.lstrip().startswith("%YAML"):
        return _opencv(path)
    try:
        from ruamel.yaml import YAML

        data = YAML(typ="safe").load(text)
    except Exception as e:
        raise UserError(f"{path}: unreadable calibration ({type(e).__name__}); give OpenCV or ROS camera_info YAML") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: unreadable calibration; give OpenCV or ROS camera_info YAML")
    try:
        K = data.get("camera_matrix", data.get("K"))
        K = np.asarray(K["data"] if isinstance(K, dict) else K, float).reshape(3, 3)
        D = data.get("distortion_coefficients", data.get("D"))
        D = None if D is None else np.asarray(D["data"] if isinstance(D, dict) else D, float).ravel()
        w, h = int(data["image_width"]), int(data["image_height"])
    except (KeyError, TypeError, ValueError):
        raise UserError(f"{path}: calibration needs camera_matrix (3x3), image_width and image_height") from None
    if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise UserError(f"{path}: camera_matrix has non-finite or non-positive focal lengths")
    return Camera(K, w, h, D if D is not None and np.any(D) else None)


def _opencv(path: Path) -> Camera:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        K = fs.getNode("camera_matrix").mat()
        D = fs.getNode("distortion_coefficients").mat()
        w, h = int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())
    finally:
        fs.release()
    if K is None or K.shape != (3, 3) or w <= 0 or h <= 0:
        raise UserError(f"{path}: OpenCV calibration needs camera_matrix (3x3), image_width and image_height")
    return Camera(K.astype(float), w, h, None if D is None or not np.any(D) else D.ravel().astype(float))


def save_calibration(camera: Camera, path: str | Path) -> None:
    """Write OpenCV FileStorage YAML."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", camera.width)
    fs.write("image_height", camera.height)
    fs.write("camera_matrix", np.asarray(camera.K, float))
    fs.write("distortion_coefficients",
             np.zeros((1, 5)) if camera.distortion is None else np.asarray(camera.distortion, float).reshape(1, -1))
    fs.release()
