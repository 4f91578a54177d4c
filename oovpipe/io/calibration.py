"""Camera calibration files: OpenCV FileStorage YAML, ROS camera_info YAML and ViSP camera XML.

Every way a file can be wrong ends in one ``UserError`` that names the file: YAML that does not
parse, a matrix of the wrong size, a focal length that is not positive, an image size that is not,
distortion coefficients that cannot be read, are not 4, 5, 8, 12 or 14 (OpenCV's models) or not
finite, and a fisheye model this pinhole pipeline does not undistort.

ViSP's XML (``vpXmlParserCamera``: ``<root><camera><image_width/><image_height/><model><type>
perspectiveProjWithoutDistortion | perspectiveProjWithDistortion</type><px/><py/><u0/><v0/>
[<kud/><kdu/>]</model></camera></root>``, or a tracker configuration's ``<conf><camera><px/>...``)
maps onto OpenCV's model exactly: ViSP projects u = u0 + px x (1 + kud r^2) with x, y and r^2 =
x^2 + y^2 in normalised undistorted coordinates, which is OpenCV's radial model with k1 = kud and
every other coefficient 0. ``kdu`` is ViSP's own approximate inverse (distorted to undistorted);
OpenCV inverts k1 numerically, so ``kdu`` is not needed and not read. Where a camera has both
models, the one with distortion is taken (the frames are raw). An XML without an image size takes
``image_size`` from the caller (the images it calibrates), or is refused.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.geometry import Camera
from oovpipe.io.undistort import check_distortion

_WHAT = "give OpenCV FileStorage YAML (camera_matrix, distortion_coefficients, image_width, image_height) or ROS camera_info YAML"


def load_calibration(path: str | Path, image_size: tuple[int, int] | None = None) -> Camera:
    """Read ``path`` as OpenCV YAML (``camera_matrix``/``K``, ``distortion_coefficients``/``D``,
    ``image_width``, ``image_height``), ROS camera_info YAML (also ``distortion_model``) or ViSP
    camera XML. ``image_size`` (width, height): the size for a ViSP XML that gives none."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: calibration file not found")
    text = path.read_text(errors="replace")
    if path.suffix.lower() == ".xml" or text.lstrip().startswith("<"):
        return _visp_xml(path, text, image_size)
    if text.lstrip().startswith("%YAML") or "!!opencv-matrix" in text:
        return _opencv(path)
    try:
        from ruamel.yaml import YAML

        data = YAML(typ="safe").load(text)
    except Exception as e:
        raise UserError(f"{path}: unreadable calibration ({type(e).__name__}); {_WHAT}") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: the calibration is not a YAML mapping of named fields; {_WHAT}")

    def matrix(*keys):
        for k in keys:
            if k in data:
                v = data[k]
                return v["data"] if isinstance(v, dict) and "data" in v else v
        return None

    try:
        K = np.asarray(matrix("camera_matrix", "K", "k"), float)
    except (TypeError, ValueError):
        raise UserError(f"{path}: camera_matrix is not a 3x3 matrix of numbers") from None
    return _camera(path, K, matrix("distortion_coefficients", "D", "d"),
                   data.get("image_width", data.get("width")), data.get("image_height", data.get("height")),
                   data.get("distortion_model"))


def _camera(path: Path, K, D, width, height, model=None) -> Camera:
    """The checked ``Camera`` (each check one ``UserError`` naming ``path``)."""
    if K is None or np.size(K) != 9:
        raise UserError(f"{path}: calibration needs camera_matrix, a 3x3 matrix (got "
                        f"{'none' if K is None or np.size(K) == 0 else f'{np.size(K)} numbers'})")
    K = np.asarray(K, float).reshape(3, 3)
    if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise UserError(f"{path}: camera_matrix has non-finite or non-positive focal lengths (fx {K[0, 0]:g}, "
                        f"fy {K[1, 1]:g}); fix the calibration")
    if not np.allclose(K[2], [0, 0, 1]):
        raise UserError(f"{path}: camera_matrix's last row is {K[2].tolist()}, not [0, 0, 1]; fix the calibration")
    try:
        w, h = _whole(width), _whole(height)
    except (TypeError, ValueError):
        raise UserError(f"{path}: image_width and image_height must be whole numbers of pixels "
                        f"(got {width!r} x {height!r})") from None
    if w <= 0 or h <= 0:
        raise UserError(f"{path}: image size {w}x{h} is not positive; image_width and image_height give the "
                        "size of the calibrated images in pixels")
    try:
        D = check_distortion(D, str(model) if model else None)
    except ValueError as e:
        raise UserError(f"{path}: {e}") from None
    return Camera(K, w, h, D)


def _whole(v) -> int:
    if v is None or isinstance(v, bool):
        raise TypeError
    f = float(v)
    if not np.isfinite(f) or f != int(f):
        raise ValueError
    return int(f)


def _node_values(node) -> np.ndarray | None:
    """A FileStorage node as a flat float array: an ``!!opencv-matrix``, a plain sequence of
    numbers or one number; None when absent. Raises ``ValueError`` for anything else."""
    if node.isNone():
        return None
    if node.isMap():
        # an !!opencv-matrix read by hand: OpenCV 5.1's FileNode.mat() on a malformed one (a key
        # misspelt, rows x cols not the data's length) corrupts memory after its assertion, and the
        # process dies later (fuzzed in tests/test_fuzz_readers.py)
        rows, cols, data = (node.getNode(k) for k in ("rows", "cols", "data"))
        if not (rows.isInt() and cols.isInt() and data.isSeq()):
            raise ValueError
        values = _node_values(data)
        if values.size != rows.real() * cols.real():
            raise ValueError
        return values
    if node.isSeq():
        items = [node.at(i) for i in range(node.size())]
        if not all(it.isReal() or it.isInt() for it in items):
            raise ValueError
        return np.array([it.real() for it in items], float)
    if node.isReal() or node.isInt():
        return np.array([node.real()], float)
    raise ValueError


_FIELDS = {  # what _opencv reads: (names, what it must be)
    "K": (("camera_matrix", "K"), "a 3x3 !!opencv-matrix or a list of 9 numbers"),
    "D": (("distortion_coefficients", "D"), "an !!opencv-matrix or a list of numbers"),
    "w": (("image_width",), "a whole number"),
    "h": (("image_height",), "a whole number"),
}


def _opencv(path: Path) -> Camera:
    try:
        # a YAML syntax error comes out of OpenCV 5.1's Python binding as SystemError (with a
        # traceback of its own), a node of the wrong kind as cv2.error
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):
        raise UserError(f"{path}: not valid OpenCV FileStorage YAML (a syntax error); {_WHAT}") from None
    if not fs.isOpened():
        raise UserError(f"{path}: OpenCV cannot open it as FileStorage YAML; {_WHAT}")
    values = {}
    try:
        if not fs.root().isMap():
            raise UserError(f"{path}: the calibration is not a mapping of named fields; {_WHAT}")
        for key, (names, what) in _FIELDS.items():
            node = next((n for n in map(fs.getNode, names) if not n.isNone()), fs.getNode(names[0]))
            try:
                values[key] = _node_values(node)
            except (ValueError, cv2.error):
                raise UserError(f"{path}: {names[0]} cannot be read (it must be {what})") from None
        node = fs.getNode("distortion_model")
        model = node.string() if node.isString() else None
    finally:
        fs.release()
    size = [None if v is None or v.size != 1 else v[0] for v in (values["w"], values["h"])]
    return _camera(path, values["K"], values["D"], *size, model)


_VISP_MODELS = ("perspectiveProjWithDistortion", "perspectiveProjWithoutDistortion")
_VISP_WHAT = ("give ViSP's camera XML (<root><camera> with <image_width>, <image_height> and <model> holding "
              "<type>, <px>, <py>, <u0>, <v0>, and <kud> with distortion)")


def _visp_xml(path: Path, text: str, image_size: tuple[int, int] | None) -> Camera:
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise UserError(f"{path}: not well-formed XML ({e}); {_VISP_WHAT}") from None
    camera = root if root.tag == "camera" else root.find(".//camera")
    if camera is None:
        raise UserError(f"{path}: no <camera> element; {_VISP_WHAT}")
    models = {(m.findtext("type") or "").strip(): m for m in camera.findall("model")}
    unknown = [t for t in models if t not in _VISP_MODELS]
    if models and not any(t in models for t in _VISP_MODELS):
        raise UserError(f"{path}: camera model {unknown[0]!r} is not read (oovpipe undistorts pinhole models: "
                        f"{', '.join(_VISP_MODELS)}); recalibrate with one of those")
    # a tracker configuration (<conf><camera><px>...) has the parameters in <camera> itself
    model = next((models[t] for t in _VISP_MODELS if t in models), camera)

    def number(node, tag: str, required: bool = True) -> float | None:
        value = node.findtext(tag)
        if value is None:
            if required:
                raise UserError(f"{path}: <camera> has no <{tag}>; {_VISP_WHAT}")
            return None
        try:
            return float(value)
        except ValueError:
            raise UserError(f"{path}: <{tag}> is {value.strip()!r}, not a number; fix the calibration") from None

    px, py, u0, v0 = (number(model, t) for t in ("px", "py", "u0", "v0"))
    kud = number(model, "kud", required=model.findtext("type", "").strip() == _VISP_MODELS[0])
    width, height = number(camera, "image_width", False), number(camera, "image_height", False)
    if width is None or height is None:
        if image_size is None:
            raise UserError(f"{path}: the camera XML gives no image size; add <image_width> and <image_height> to "
                            "<camera> (the size of the calibrated images), or use it with --images, whose frames "
                            "give the size")
        width, height = image_size
    K = np.array([[px, 0, u0], [0, py, v0], [0, 0, 1]], float)
    D = None if not kud else [kud, 0.0, 0.0, 0.0, 0.0]   # OpenCV's k1 = ViSP's kud, exactly
    return _camera(path, K, D, width, height)


def save_calibration(camera: Camera, path: str | Path) -> None:
    """Write OpenCV FileStorage YAML."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", camera.width)
    fs.write("image_height", camera.height)
    fs.write("camera_matrix", np.asarray(camera.K, float))
    fs.write("distortion_coefficients",
             np.zeros((1, 5)) if camera.distortion is None else np.asarray(camera.distortion, float).reshape(1, -1))
    fs.release()
