"""The picture polish (``pose/picture.py``): a pose degrees and centimetres off is brought back by
aligning the object's picture textures to the image; a view of faces without a picture, or a fit
that would turn too far, leaves the pose; the object asks for the step with [tracking] pictures."""

import cv2
import numpy as np
import pytest

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, rotation_deg
from oovpipe.objects import load_object
from oovpipe.pose.picture import PictureConfig, picture_polish
from oovpipe.synth.render import render

BOX = """name = "box"
[keypoints]
names = ["a", "b", "c", "d"]
points = [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]
[[parts]]
name = "b"
center = [0.05, 0.05, 0.05]
size = [0.1, 0.1, 0.1]
{texture}
[tracking]
edges = true
{pictures}
"""


def _picture(w: int = 160, h: int = 160) -> np.ndarray:
    """Blobs, bars and text on a ramp, nothing symmetric: [h x w x 3] uint8 RGB."""
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([x * 200 // w, y * 200 // h, 90 + 0 * x], axis=2).astype(np.uint8)
    cv2.rectangle(img, (15, 20), (70, 55), (250, 250, 250), -1)
    cv2.circle(img, (115, 110), 28, (30, 30, 180), -1)
    cv2.line(img, (10, 150), (150, 80), (0, 0, 0), 6)
    cv2.putText(img, "oov", (20, 120), cv2.FONT_HERSHEY_SIMPLEX, 1.1, (0, 0, 0), 3)
    return img


def _box(tmp_path, textured: bool = True, pictures: bool = True):
    cv2.imwrite(str(tmp_path / "pic.png"), cv2.cvtColor(_picture(), cv2.COLOR_RGB2BGR))
    (tmp_path / "box.toml").write_text(BOX.format(texture='texture = "pic.png"' if textured else "",
                                                  pictures="pictures = true" if pictures else ""))
    return load_object(tmp_path / "box.toml")


def _view(obj, camera: Camera, eye=(0.16, -0.2, 0.19)):
    """A view of the box from ``eye`` (from its centre, metres) and the pose it was rendered at."""
    centre = obj.mesh.vertices.mean(0)
    pose = Pose.look_at(centre + np.asarray(eye), centre)
    image = render(obj, camera, pose, np.random.default_rng(0), background=np.full((240, 320, 3), 200, np.uint8)).image
    return pose, image


def _off(obj, pose: Pose, deg: float, depth: float) -> Pose:
    """``pose`` turned by ``deg`` about the object's centre and moved ``depth`` of its distance along the view."""
    w = np.array([0.3, -0.8, 0.5])
    R = Pose.from_rotvec(np.radians(deg) * w / np.linalg.norm(w), np.zeros(3)).R
    c = pose.apply(obj.mesh.vertices.mean(0)[None])[0]
    return Pose(R @ pose.R, R @ (pose.t - c) + c * (1 + depth))


def test_a_pose_degrees_off_comes_back_onto_the_picture(tmp_path):
    obj, camera = _box(tmp_path), Camera.from_fov(320, 240, 60)
    truth, image = _view(obj, camera)
    start = _off(obj, truth, 7.0, 0.08)
    fit = picture_polish(image, camera, obj, start)
    assert fit.points >= 100 and fit.pose is not start
    assert rotation_deg(fit.pose.R, truth.R) < 1.0, rotation_deg(fit.pose.R, truth.R)
    assert np.linalg.norm(fit.pose.t - truth.t) < 0.01 * np.linalg.norm(truth.t)
    assert fit.ncc[1] > max(fit.ncc[0], 0.9), fit.ncc
    # only the view's own pixels count: a mask of the left half still holds the pose
    mask = np.zeros(image.shape[:2], np.uint8)
    mask[:, :160] = 255
    half = picture_polish(image, camera, obj, start, mask=mask)
    assert rotation_deg(half.pose.R, truth.R) < 1.5


def test_faces_without_a_picture_or_too_far_a_turn_leave_the_pose(tmp_path):
    camera = Camera.from_fov(320, 240, 60)
    plain = _box(tmp_path, textured=False, pictures=False)
    truth, image = _view(plain, camera)
    start = _off(plain, truth, 5.0, 0.0)
    fit = picture_polish(image, camera, plain, start)       # a flat colour tells nothing: it does not run
    assert fit.pose is start and fit.points == 0
    obj = _box(tmp_path)
    truth, image = _view(obj, camera)
    start = _off(obj, truth, 5.0, 0.0)
    assert picture_polish(image, camera, obj, start).pose is not start
    assert picture_polish(image, camera, obj, start, PictureConfig(max_turn_deg=1.0)).pose is start
    assert picture_polish(np.full_like(image, 200), camera, obj, start).pose is start   # nothing there to align


def test_the_object_asks_for_the_picture_step(tmp_path):
    from oovpipe.evaluate.compare import polish_name
    from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter

    obj = _box(tmp_path)
    assert obj.pictures and load_object("cube").pictures and not load_object("chair").pictures
    pf = ParticleFilter(ParticleConfig(particles=10))
    pf.reset(Camera.from_fov(320, 240), obj, None)
    assert [s.name for s in pf.steps][-2:] == ["edges", "pictures"]
    pf = ParticleFilter(ParticleConfig(particles=10, pictures=False))
    pf.reset(Camera.from_fov(320, 240), obj, None)
    assert "pictures" not in [s.name for s in pf.steps]
    assert polish_name(obj) == "+edges+pictures" and polish_name(load_object("chair")) is None
    with pytest.raises(UserError, match="no picture textures"):   # --set pictures=true on the chair
        ParticleFilter(ParticleConfig(particles=10, pictures=True)).reset(Camera.from_fov(320, 240), load_object("chair"), None)
    with pytest.raises(UserError, match="picture textures"):   # nothing to align on
        _box(tmp_path, textured=False)
    (tmp_path / "bad.toml").write_text(BOX.format(texture="", pictures='pictures = "yes"'))
    with pytest.raises(UserError, match="tracking.pictures"):
        load_object(tmp_path / "bad.toml")


def test_only_the_faces_with_a_picture_count(tmp_path):
    # a face left in the flat colour (one a baked texture never saw) and its border tell nothing
    from oovpipe.pose.appearance import render_flat
    from oovpipe.pose.picture import textured_pixels

    cv2.imwrite(str(tmp_path / "pic.png"), cv2.cvtColor(_picture(), cv2.COLOR_RGB2BGR))
    (tmp_path / "one.toml").write_text(BOX.format(texture='texture = "pic.png"\ntexture_faces = ["-y"]', pictures=""))
    obj, camera = load_object(tmp_path / "one.toml"), Camera.from_fov(320, 240, 60)
    pose, _ = _view(obj, camera, eye=(0.25, -0.3, 0.22))
    gray, face, _ = render_flat(obj, camera, pose)
    on = textured_pixels(gray, face, PictureConfig())
    shown = np.unique(face[face >= 0])
    assert len(shown) >= 4          # three sides of the box in view, two triangles or more each
    pictured = np.unique(face[on])
    assert 0 < len(pictured) < len(shown)
    assert all(gray[face == f].std() > 10 for f in pictured)
    assert on.sum() < 0.9 * sum((face == f).sum() for f in pictured)   # their border left out


def test_the_step_runs_while_part_of_the_object_is_out_of_the_frame(tmp_path):
    # picture.when = "partial" (the default): with all of the object in view its outline holds the
    # pose and the step leaves the estimate; a close-up is polished; "always" polishes both
    from oovpipe.frame import Frame
    from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter
    from oovpipe.pose.picture import wholly_in_view
    from oovpipe.pose.steps import FrameContext
    from oovpipe.pose.steps.pictures import PicturePolish

    obj, camera = _box(tmp_path), Camera.from_fov(320, 240, 60)
    results = {}
    for name, eye in (("whole", (0.35, -0.45, 0.4)), ("close", (0.08, -0.1, 0.1))):
        truth, image = _view(obj, camera, eye)
        assert wholly_in_view(camera, obj, truth) == (name == "whole")
        start = _off(obj, truth, 5.0, 0.03)
        for when in ("partial", "always"):
            pf = ParticleFilter(ParticleConfig(particles=10, picture=PictureConfig(when=when)))
            pf.reset(camera, obj, start)
            out = PicturePolish()(pf, FrameContext(Frame(0, 0, image, camera), None, False), start)
            results[name, when] = None if out is None else rotation_deg(out.R, truth.R)
    assert results["whole", "partial"] is None
    assert results["whole", "always"] < 1.5 and results["close", "partial"] < 1.5 and results["close", "always"] < 1.5, results
    with pytest.raises(UserError, match="picture.when"):
        PictureConfig(when="sometimes")
