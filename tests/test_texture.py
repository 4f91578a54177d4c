"""``oovpipe texture`` (issue 29, item 3): baked from a recording the test renders itself of a box
with a known picture on its faces, the textured object it writes renders like the original from
new views; and its bad input (a recording without poses, frames without poses): one line, exit 2,
no output. No ViSP data."""

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from oovpipe.cli import app
from oovpipe.geometry import Camera, Pose
from oovpipe.io.mcap_sink import RecordingWriter
from oovpipe.objects import load_object
from oovpipe.objects.bake_texture import planar_facets
from oovpipe.synth.render import RenderConfig, render

FLAT = RenderConfig(ambient=(1.0, 1.0), diffuse=(0.0, 0.0), tint=0.0, noise_std=(0.0, 0.0), blur_prob=0.0)
CAM = Camera.from_fov(320, 240, 60.0)
BOX = """name = "box"
[keypoints]
names = ["a", "b", "c"]
points = [[-0.05, -0.05, 0], [0.05, -0.05, 0], [0.05, 0.05, 0.1]]
[[parts]]
center = [0, 0, 0.05]
size = [0.1, 0.1, 0.1]
color = [255, 255, 255]
texture = "picture.png"
"""


def eye_pose(az_deg: float, el_deg: float, r: float = 0.3) -> Pose:
    az, el = np.radians(az_deg - 90), np.radians(el_deg)
    c = np.array([0, 0, 0.05])
    return Pose.look_at(c + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]), c)


@pytest.fixture(scope="module")
def box_recording(tmp_path_factory):
    """The box TOML with an asymmetric picture (so that a face turned or mirrored in the bake shows)
    and a recording of it from 16 views around and above it, each with its pose."""
    d = tmp_path_factory.mktemp("box")
    rng = np.random.default_rng(3)
    pic = cv2.resize(rng.integers(0, 256, (6, 6, 3)).astype(np.uint8), (96, 96), interpolation=cv2.INTER_CUBIC)
    cv2.imwrite(str(d / "picture.png"), pic)
    (d / "box.toml").write_text(BOX)
    obj = load_object(d / "box.toml")
    with RecordingWriter(d / "box.mcap", {"object": "box"}, image_format="png") as w:
        w.calibration(CAM, 0)
        for i, (az, el) in enumerate((a, e) for e in (20, 50) for a in range(-180, 180, 45)):
            pose = eye_pose(az + 10, el)
            ns = 1 + i * 33_000_000
            w.image(render(obj, CAM, pose, np.random.default_rng(i), FLAT, np.zeros((240, 320, 3), np.uint8)).image, ns)
            w.pose(pose, ns)
    return d


def test_planar_facets_of_a_box_are_its_six_sides(box_recording):
    facets = planar_facets(load_object(box_recording / "box.toml").mesh)
    assert len(facets) == 6 and all(len(f.triangles) == 2 for f in facets)
    assert np.allclose(sorted(tuple(np.round(f.extent, 6)) for f in facets), [(0.1, 0.1)] * 6)


def bake_cli(toml, rec, out):
    r = CliRunner().invoke(app, ["texture", str(toml), str(rec), "--out", str(out), "--size", "96"])
    assert r.exit_code == 0, r.output
    return r.output


def assert_renders_alike(orig, baked):
    black = np.zeros((240, 320, 3), np.uint8)
    for az, el in ((0, 35), (100, 30), (-130, 60)):   # views between those baked from
        pose = eye_pose(az, el, 0.25)
        a = render(orig, CAM, pose, np.random.default_rng(0), FLAT, black)
        b = render(baked, CAM, pose, np.random.default_rng(0), FLAT, black)
        both = cv2.erode((a.mask & b.mask).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        assert both.sum() > 0.5 * a.mask.sum()
        x, y = a.image[both].astype(float).ravel(), b.image[both].astype(float).ravel()
        corr = np.corrcoef(x, y)[0, 1]
        assert corr > 0.9, f"view az {az} el {el}: the baked object renders with correlation {corr:.2f}"
        assert np.abs(x - y).mean() < 20


def test_texture_recovers_the_face_pictures(box_recording, tmp_path):
    out = tmp_path / "baked"
    assert "6 faces from 16 frames" in bake_cli(box_recording / "box.toml", box_recording / "box.mcap", out)
    for f in ("box.toml", "box.obj", "box.mtl", "box.png", "box-views.png"):
        assert (out / f).is_file()
    orig, baked = load_object(box_recording / "box.toml"), load_object(out / "box.toml")
    assert baked.keypoint_names == orig.keypoint_names and np.allclose(baked.keypoints, orig.keypoints)
    assert (baked.view_azimuth_deg, baked.view_elevation_deg) == (orig.view_azimuth_deg, orig.view_elevation_deg)
    assert baked.mesh.pictures, "the baked object must carry its picture"
    assert baked.pictures and not orig.pictures, "the baked object polishes on its pictures"
    assert_renders_alike(orig, baked)
    # an OBJ's triangles (split along its UV seams when read) are grouped back into the six faces,
    # and baking the baked object again keeps the look
    again = tmp_path / "again"
    assert "6 faces from 16 frames" in bake_cli(out / "box.toml", box_recording / "box.mcap", again)
    assert_renders_alike(orig, load_object(again / "box.toml"))


def test_texture_refuses_a_recording_without_poses(tmp_path, box_recording):
    rec = tmp_path / "nopose.mcap"
    with RecordingWriter(rec) as w:
        w.calibration(CAM, 0)
        w.image(np.zeros((240, 320, 3), np.uint8), 1)
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["texture", str(box_recording / "box.toml"), str(rec), "--out", str(out)])
    assert r.exit_code == 2
    assert "no poses" in r.output and str(rec) in r.output and len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def test_texture_refuses_frames_without_poses(tmp_path, box_recording):
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["texture", str(box_recording / "box.toml"), str(box_recording / "box.mcap"),
                                 "--out", str(out), "--frames", "100-120"])
    assert r.exit_code == 2
    assert "no frame in the selection carries a pose" in r.output and len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def test_texture_refuses_an_atlas_too_large(tmp_path, box_recording):
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["texture", str(box_recording / "box.toml"), str(box_recording / "box.mcap"),
                                 "--out", str(out), "--size", "8192"])
    assert r.exit_code == 2
    assert "6 planar faces" in r.output and "--size" in r.output and len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def test_the_baked_toml_keeps_nested_tracking_tables():
    # the built-in cube's [tracking.search] is written as an inline table and reads back the same
    import tomllib

    from oovpipe.objects.bake_texture import dump_toml

    data = {"name": "x", "mesh": "x.obj", "tracking": {"edges": True, "search": {"accept": 1.0}, "pictures": True}}
    assert tomllib.loads(dump_toml(data)) == data
