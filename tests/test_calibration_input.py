"""Bad calibrations, photo folders and image sizes: the command (in-process, ``conftest.oovpipe``)
prints one line on stderr that names the file, and exits with 2 (no traceback)."""

import cv2
import numpy as np
import pytest
from conftest import assert_one_line, oovpipe

from oovpipe.geometry import Camera
from oovpipe.io.calibration import save_calibration
from oovpipe.io.mcap_sink import RecordingWriter

OPENCV = """%YAML:1.0
---
image_width: {w}
image_height: {h}
camera_matrix: !!opencv-matrix
   rows: {rows}
   cols: 3
   dt: d
   data: {K}
distortion_coefficients: {D}
"""
ROS = """image_width: 64
image_height: 48
camera_name: cam
camera_matrix: {{rows: 3, cols: 3, data: [50, 0, 32, 0, 50, 24, 0, 0, 1]}}
distortion_model: {model}
distortion_coefficients: {{rows: 1, cols: {n}, data: {D}}}
"""
K9 = "[50, 0, 31.5, 0, 50, 23.5, 0, 0, 1]"


def _opencv(w=64, h=48, rows=3, K=K9, D="[0.1, -0.01, 0, 0, 0]"):
    return OPENCV.format(w=w, h=h, rows=rows, K=K, D=D)


CALIBRATIONS = {
    "yaml-syntax": ("%YAML:1.0\ncamera_matrix: [1, 2\n", "not valid OpenCV FileStorage YAML"),
    "six-coefficients": (_opencv(D="[0.1, -0.01, 0, 0, 0, 0.2]"), "6 distortion coefficients"),
    "nan-coefficient": (_opencv(D="[.nan, -0.01, 0, 0, 0]"), "non-finite"),
    "unreadable-coefficients": (_opencv(D="abc"), "distortion_coefficients cannot be read"),
    "ros-unreadable-coefficients": (ROS.format(model="plumb_bob", n=5, D="[a, 0, 0, 0, 0]"), "not a list of numbers"),
    "ros-fisheye": (ROS.format(model="equidistant", n=4, D="[0.1, 0, 0, 0]"), "fisheye"),
    "matrix-size": (_opencv(rows=2, K="[50, 0, 31.5, 0, 50, 23.5]"), "camera_matrix"),
    "ros-matrix-size": ("image_width: 64\nimage_height: 48\ncamera_matrix: {rows: 2, cols: 3, data: [50, 0, 32, 0, 50, 24]}\n",
                        "3x3 matrix (got 6 numbers)"),
    "negative-focal": (_opencv(K="[-50, 0, 31.5, 0, 50, 23.5, 0, 0, 1]"), "non-positive focal"),
    "zero-width": (_opencv(w=0), "image size 0x48 is not positive"),
    "negative-height": (_opencv(h=-48), "is not positive"),
    "ros-not-a-mapping": ("- 50\n- 0\n- 32\n", "not a YAML mapping"),
    "opencv-sequence": ("%YAML:1.0\n---\n- 50\n- 0\n", "not a mapping of named fields"),
    "twelve-coefficients": (_opencv(D="[0.1, -0.01, 0, 0, 0, 0, 0, 0, 0.001, 0, 0, 0]"), "no distortion_model name"),
}


@pytest.fixture
def photos(tmp_path):
    d = tmp_path / "photos"
    d.mkdir()
    cv2.imwrite(str(d / "p1.png"), np.full((48, 64, 3), 90, np.uint8))
    return d


@pytest.mark.parametrize("case", sorted(CALIBRATIONS))
def test_bad_calibration_is_one_line_naming_the_file(case, photos, tmp_path):
    text, message = CALIBRATIONS[case]
    cal = tmp_path / f"{case}.yaml"
    cal.write_text(text)
    out = tmp_path / "out.mcap"
    line = assert_one_line(oovpipe("record", "--images", photos, "--calib", cal, "--out", out), cal)
    assert message in line
    assert not out.exists() and not list(tmp_path.glob("*.part"))


def _cal(tmp_path, w=64, h=48, D=None):
    p = tmp_path / f"cal{w}x{h}.yaml"
    save_calibration(Camera(np.array([[50.0, 0, (w - 1) / 2], [0, 50, (h - 1) / 2], [0, 0, 1]]), w, h, D), p)
    return p


def test_photo_folder_without_images(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("no photos here")
    line = assert_one_line(oovpipe("record", "--images", empty, "--calib", _cal(tmp_path), "--out", tmp_path / "o.mcap"),
                           empty)
    assert "no images" in line
    assert "no such folder" in assert_one_line(
        oovpipe("record", "--images", tmp_path / "nope", "--calib", _cal(tmp_path), "--out", tmp_path / "o.mcap"))


def test_photos_of_another_size_than_the_calibration(photos, tmp_path):
    cal = _cal(tmp_path, 80, 60, np.array([0.1, -0.01, 0, 0, 0]))
    line = assert_one_line(oovpipe("record", "--images", photos, "--calib", cal, "--out", tmp_path / "o.mcap"),
                           photos / "p1.png")
    assert "64x48 but the calibration is 80x60" in line


def test_recording_whose_images_are_not_its_calibrations_size(tmp_path):
    rec = tmp_path / "sizes.mcap"
    with RecordingWriter(rec) as w:
        w.calibration(Camera.from_fov(80, 60), 0)
        w.image(np.zeros((48, 64, 3), np.uint8), 1)
    line = assert_one_line(oovpipe("replay", rec, "--rrd", tmp_path / "r.rrd"), rec)
    assert "64x48 but the calibration is 80x60" in line
    # --calib of another size than the recording's images: the same line
    ok = tmp_path / "ok.mcap"
    with RecordingWriter(ok) as w:
        w.calibration(Camera.from_fov(64, 48), 0)
        w.image(np.zeros((48, 64, 3), np.uint8), 1)
    line = assert_one_line(oovpipe("track", ok, "--calib", _cal(tmp_path, 80, 60), "--object", "chair", "--oracle",
                                   "--no-log"), ok)
    assert "calibration is 80x60" in line


def test_recording_with_a_calibration_of_seven_coefficients(tmp_path):
    rec = tmp_path / "seven.mcap"
    with RecordingWriter(rec) as w:
        from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

        w._write("/camera/calibration", CameraCalibration(width=64, height=48, distortion_model="plumb_bob",
                                                          D=[0.1] * 7, K=[50, 0, 32, 0, 50, 24, 0, 0, 1]), 0)
        w.image(np.zeros((48, 64, 3), np.uint8), 1)
    line = assert_one_line(oovpipe("inspect", rec), rec)
    assert "7 distortion coefficients" in line
