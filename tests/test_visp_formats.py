"""ViSP's formats where a user has them (issue 29, items 1-2): a ``.cao`` model as an object's
mesh, a camera XML as a calibration, PGM/PPM frames (8 and 16 bit) and reference poses onto a
recording with ``record --poses``; and their bad input: one line naming the file, exit 2, no file.
Every file here is made by the test (no ViSP data)."""

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from oovpipe.cli import app
from oovpipe.geometry import Camera, Pose, project
from oovpipe.io.calibration import load_calibration
from oovpipe.io.capture import read_image
from oovpipe.io.mcap_source import McapSource
from oovpipe.objects import load_object
from oovpipe.objects.cao import read_cao
from oovpipe.raster import rasterise
from oovpipe.synth.render import RenderConfig, render

# a 0.1 m cube as ViSP writes one, corner 0 at the origin, x in [-0.1, 0]
CUBE_POINTS = """8
0 0 0
-0.1 0 0
-0.1 0.1 0
0 0.1 0
0 0 0.1
-0.1 0 0.1
-0.1 0.1 0.1
0 0.1 0.1   # point 7
"""
CUBE_FACES = "6\n4 0 4 5 1\n4 1 5 6 2\n4 6 7 3 2\n4 3 7 4 0\n4 0 1 2 3\n4 7 6 5 4 # the top\n"
CUBE_CAO = f"V1\n# 3D Points\n{CUBE_POINTS}# 3D Lines\n0\n# Faces from 3D lines\n0\n# Faces from 3D points\n{CUBE_FACES}" \
           "# 3D cylinders\n0\n# 3D circles\n0\n"
KEYPOINTS = '[keypoints]\nnames = ["a", "b", "c"]\npoints = [[0, 0, 0], [-0.1, 0, 0], [0, 0, 0.1]]\n'
K = np.array([[500.0, 0, 80], [0, 500.0, 60], [0, 0, 1]])
XML = """<?xml version="1.0"?>
<root>
  <camera>
    <name>Camera</name>
    <image_width>160</image_width>
    <image_height>120</image_height>
    <model>
      <type>perspectiveProjWithoutDistortion</type>
      <px>500</px><py>500</py><u0>80</u0><v0>60</v0>
    </model>
    <model>
      <type>perspectiveProjWithDistortion</type>
      <px>500</px><py>500</py><u0>80</u0><v0>60</v0><kud>-0.2</kud><kdu>0.21</kdu>
    </model>
  </camera>
</root>
"""
PINHOLE_XML = """<conf><camera><u0>80</u0><v0>60</v0><px>500</px><py>500</py></camera></conf>"""


def _pose(i: int) -> Pose:
    """A camera 0.6 m off the cube, turning a little each frame."""
    return Pose.from_rotvec([2.2 + 0.02 * i, 0.3, 0.1], [0.05, 0.0, 0.6])


def test_cao_object_loads_in_its_own_frame_and_renders(tmp_path):
    (tmp_path / "cube.cao").write_text(CUBE_CAO)
    (tmp_path / "cube.toml").write_text('name = "c"\nmesh = "cube.cao"\n' + KEYPOINTS)
    obj = load_object(tmp_path / "cube.toml")
    assert obj.mesh.vertices[0].tolist() == [0, 0, 0] and obj.mesh.vertices[6].tolist() == [-0.1, 0.1, 0.1]
    assert len(obj.mesh.faces) == 12 and len(obj.mesh.edges()) == 12   # 6 quads as 2 fans each; 12 cube edges
    np.testing.assert_allclose(obj.centre, [-0.05, 0.05, 0.05])           # not recentred
    cam = Camera(K, 160, 120)
    pose = Pose.look_at([0.3, -0.3, 0.4], obj.centre)
    r = render(obj, cam, pose, np.random.default_rng(0), RenderConfig(), np.zeros((120, 160, 3), np.uint8))
    hull = cv2.convexHull(project(cam, pose, obj.mesh.vertices).astype(np.float32))
    inside = np.zeros((120, 160), np.uint8)
    cv2.fillConvexPoly(inside, np.round(hull).astype(np.int32), 1)
    covered = rasterise(obj.mesh, cam, pose)[0] >= 0
    assert covered.sum() > 500 and (covered & (inside > 0)).sum() >= 0.98 * covered.sum()
    assert (inside > 0).sum() <= 1.05 * covered.sum()   # the faces turned towards it are all drawn, none culled
    assert r.image[covered].mean() > r.image[~covered].mean() + 40   # shaded grey on a black background


def test_cao_parts_faces_from_lines_and_v2(tmp_path):
    # a part loaded twice, shifted by t and turned by tu in degrees, and a square face from 4 lines
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "cube.cao").write_text(CUBE_CAO)
    square = ("V2\n4\n0 0 0 1 1\n1 0 0 2 2\n1 1 0 3 3\n0 1 0 4 4\n4\n0 1\n2 1\n2 3\n3 0\n1\n4 0 1 2 3 name=top\n0\n")
    (tmp_path / "square.cao").write_text(square)
    (tmp_path / "all.cao").write_text('V1\nload("parts/cube.cao")\nload("parts/cube.cao", t=[1; 0; 0], tu=[0; 0; 90deg])\n'
                                      'load("square.cao")\n0\n0\n0\n0\n')
    v, faces = read_cao(tmp_path / "all.cao")
    assert v.shape == (20, 3) and len(faces) == 13
    np.testing.assert_allclose(v[8 + 1], [1, -0.1, 0], atol=1e-12)     # (-0.1, 0, 0) turned 90 deg about z, + t
    assert faces[12] == [16, 17, 18, 19]                                # the loop of lines, in order


def test_camera_xml_is_a_calibration(tmp_path):
    (tmp_path / "cam.xml").write_text(XML)
    cam = load_calibration(tmp_path / "cam.xml")
    np.testing.assert_allclose(cam.K, K)
    assert (cam.width, cam.height) == (160, 120) and cam.distortion.tolist() == [-0.2, 0, 0, 0, 0]
    # OpenCV's k1 = kud is ViSP's model exactly: u = u0 + px x (1 + kud r^2)
    x = np.array([[0.1, -0.05, 1.0]])
    u, _ = cv2.projectPoints(x, np.zeros(3), np.zeros(3), cam.K, cam.distortion)
    r2 = 0.1 ** 2 + 0.05 ** 2
    np.testing.assert_allclose(u.ravel(), [80 + 500 * 0.1 * (1 - 0.2 * r2), 60 - 500 * 0.05 * (1 - 0.2 * r2)])
    (tmp_path / "tracker.xml").write_text(PINHOLE_XML)   # ViSP tracker config: no size, no model
    cam = load_calibration(tmp_path / "tracker.xml", image_size=(160, 120))
    assert cam.distortion is None and (cam.width, cam.height) == (160, 120)


@pytest.mark.parametrize("depth", [8, 16])
def test_pgm_and_ppm_frames_read_like_png(tmp_path, depth):
    rng = np.random.default_rng(depth)
    gray = rng.integers(0, 256, (12, 16)).astype(np.uint8)
    color = rng.integers(0, 256, (12, 16, 3)).astype(np.uint8)
    scale = 257 if depth == 16 else 1
    cv2.imwrite(str(tmp_path / "g.pgm"), (gray.astype(np.uint16) * scale).astype(np.uint16 if depth == 16 else np.uint8))
    cv2.imwrite(str(tmp_path / "c.ppm"), (color.astype(np.uint16) * scale).astype(np.uint16 if depth == 16 else np.uint8))
    np.testing.assert_array_equal(read_image(tmp_path / "g.pgm"), np.repeat(gray[..., None], 3, 2))
    np.testing.assert_array_equal(read_image(tmp_path / "c.ppm"), color[..., ::-1])   # BGR on disk, RGB read


def test_12_bit_pgm_scales_by_its_maxval(tmp_path):
    values = np.array([[0, 4095, 2048, 1000]], np.uint16)
    (tmp_path / "d.pgm").write_bytes(b"P5\n# a 12-bit sensor\n4 1\n4095\n" + values.astype(">u2").tobytes())
    np.testing.assert_array_equal(read_image(tmp_path / "d.pgm")[0, :, 0], [0, 255, 128, 62])


def _sequence(tmp_path, n=5, depth=8):
    """n PGM frames 160x120 of the rendered cube, the camera XML, the object TOML."""
    (tmp_path / "cube.cao").write_text(CUBE_CAO)
    (tmp_path / "cube.toml").write_text('name = "c"\nmesh = "cube.cao"\n' + KEYPOINTS)
    (tmp_path / "cam.xml").write_text(PINHOLE_XML)
    obj, cam = load_object(tmp_path / "cube.toml"), Camera(K, 160, 120)
    (tmp_path / "frames").mkdir()
    for i in range(n):
        img = render(obj, cam, _pose(i), np.random.default_rng(i), RenderConfig()).image[..., 0]
        cv2.imwrite(str(tmp_path / "frames" / f"image{i:04d}.pgm"), img.astype(np.uint16) * 257 if depth == 16 else img)
    return tmp_path / "frames", tmp_path / "cam.xml"


def _pose_line(key, p: Pose) -> str:
    return f"{key} " + " ".join(f"{x:.9f}" for x in (*p.t, *p.quat())) + "\n"


@pytest.mark.parametrize("depth", [8, 16])
def test_record_images_xml_and_poses_by_index(tmp_path, depth):
    frames, xml = _sequence(tmp_path, depth=depth)
    # poses for frames 0, 1 and 3 only (and one past the end, which matches nothing)
    (tmp_path / "poses.txt").write_text("# index tx ty tz qx qy qz qw\n"
                                        + "".join(_pose_line(i, _pose(i)) for i in (0, 1, 3, 9)))
    out = tmp_path / "rec.mcap"
    r = CliRunner().invoke(app, ["record", "--images", str(frames), "--calib", str(xml), "--poses",
                                 str(tmp_path / "poses.txt"), "--object", str(tmp_path / "cube.toml"), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "5 frames, 3 with a reference pose (by index)" in r.output
    got = list(McapSource(out))
    assert [f.gt is not None for f in got] == [True, True, False, True, False]
    for f in got:
        if f.gt is not None:
            np.testing.assert_allclose(f.gt.matrix(), _pose(f.index).matrix(), atol=1e-6)
    assert (got[0].camera.width, got[0].camera.height) == (160, 120)   # the size from the frames


def test_record_poses_by_stamp_from_stamp_named_frames(tmp_path):
    frames, xml = _sequence(tmp_path, n=3)
    stamps = [1305031102.175304, 1305031102.211214, 1305031102.243211]
    for i, s in enumerate(stamps):
        (frames / f"image{i:04d}.pgm").rename(frames / f"{s:.6f}.pgm")
    # TUM lines 4 ms off the frames' stamps; the third frame has none
    (tmp_path / "traj.txt").write_text("".join(_pose_line(f"{s + 0.004:.6f}", _pose(i)) for i, s in enumerate(stamps[:2])))
    out = tmp_path / "rec.mcap"
    r = CliRunner().invoke(app, ["record", "--images", str(frames), "--calib", str(xml), "--poses",
                                 str(tmp_path / "traj.txt"), "--out", str(out)])
    assert r.exit_code == 0, r.output
    got = list(McapSource(out))
    assert [f.timestamp for f in got] == [int(round(s * 1e9)) for s in stamps]
    assert [f.gt is not None for f in got] == [True, True, False]
    np.testing.assert_allclose(got[1].gt.t, _pose(1).t, atol=1e-9)


def _bad_record(tmp_path, frames, calib, poses=None):
    out = tmp_path / "bad.mcap"
    args = ["record", "--images", str(frames), "--calib", str(calib), "--out", str(out)]
    r = CliRunner().invoke(app, args + (["--poses", str(poses)] if poses else []))
    assert r.exit_code == 2, r.output
    assert not out.exists() and not list(tmp_path.glob("bad.mcap*")), "a half-written output was left"
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def test_bad_poses_files(tmp_path):
    frames, xml = _sequence(tmp_path, n=2)
    bad = tmp_path / "bad.txt"
    bad.write_text("0 0.1 0.2 0.5 0 0 0 1\n1 0.1 0.2 oops 0 0 0 1\n")
    assert "bad.txt:2" in _bad_record(tmp_path, frames, xml, bad)
    far = tmp_path / "far.txt"
    far.write_text("7 0.1 0.2 0.5 0 0 0 1\n8 0.1 0.2 0.5 0 0 0 1\n")   # indices past the 2 frames
    line = _bad_record(tmp_path, frames, xml, far)
    assert "far.txt" in line and "matches one of the 2 frames" in line
    tum = tmp_path / "tum.txt"
    tum.write_text("1305031102.17 0.1 0.2 0.5 0 0 0 1\n")   # stamps, but frames not named by stamps
    assert "tum.txt" in _bad_record(tmp_path, frames, xml, tum)


def test_bad_pgm_size_and_camera_xml(tmp_path):
    frames, xml = _sequence(tmp_path, n=2)
    cv2.imwrite(str(frames / "image0001.pgm"), np.zeros((60, 80), np.uint8))   # half the calibration's size
    assert "image0001.pgm" in _bad_record(tmp_path, frames, xml)
    nocam = tmp_path / "nocam.xml"
    nocam.write_text("<root><lens><px>500</px></lens></root>")
    line = _bad_record(tmp_path, frames, nocam)
    assert "nocam.xml" in line and "<camera>" in line


@pytest.mark.parametrize("case", ["missing-part", "bad-point", "cylinder", "lines-only"])
def test_bad_cao(tmp_path, case):
    text = {"missing-part": 'V1\nload("gone.cao")\n' + CUBE_CAO[3:],
            "bad-point": CUBE_CAO.replace("4 0 4 5 1", "4 0 4 5 8"),
            "cylinder": CUBE_CAO.replace("# 3D cylinders\n0", "# 3D cylinders\n1\n0 6 0.02"),
            "lines-only": f"V1\n{CUBE_POINTS}2\n0 1\n1 2\n0\n0\n"}[case]
    (tmp_path / "m.cao").write_text(text)
    (tmp_path / "m.toml").write_text('name = "c"\nmesh = "m.cao"\n' + KEYPOINTS)
    (tmp_path / "cal.xml").write_text(XML)
    r = CliRunner().invoke(app, ["synth", str(tmp_path / "m.toml"), "--out", str(tmp_path / "s.mcap"), "--frames", "1"])
    assert r.exit_code == 2, r.output
    line = r.stderr.strip()
    assert "\n" not in line and ("gone.cao" if case == "missing-part" else "m.cao") in line, line
    assert {"missing-part": "not found", "bad-point": "point 8 does not exist", "cylinder": "cylinders are not read",
            "lines-only": "no faces"}[case] in line
    assert not list(tmp_path.glob("s.mcap*"))


def test_builtin_cube_is_visps_cube():
    from importlib import resources

    from oovpipe.objects.cao import read_cao

    obj = load_object("cube")
    corners, _ = read_cao(resources.files("oovpipe.objects").joinpath("data", "cube.cao"))
    np.testing.assert_allclose([corners.min(0), corners.max(0)], [[-0.084, 0, 0], [0, 0.084, 0.084]])
    np.testing.assert_allclose(obj.keypoints[:8], corners)   # the corners, in cube.cao's order
    # its textured mesh: cube.cao's corners (repeated along the texture's seams), in the same frame
    v = np.unique(np.round(obj.mesh.vertices, 9), axis=0)
    np.testing.assert_allclose(v, np.unique(np.round(corners, 9), axis=0), atol=1e-9)
    assert len(obj.mesh.faces) == 12 and len(obj.keypoints) == 14 and len(obj.mesh.pictures) == 1
