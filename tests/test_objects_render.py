import numpy as np
import pytest
from conftest import ROOT, about

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, project, visible_fraction
from oovpipe.objects import load_object
from oovpipe.synth import backgrounds
from oovpipe.synth.render import render


@pytest.mark.parametrize("name,count", [("chair", 10), ("screen", 11), ("keyboard", 9)])
def test_builtins(name, count):
    obj = load_object(name)
    assert len(obj.keypoints) == len(obj.keypoint_names) == count
    assert 0.3 < obj.diameter < 1.5  # real-world sizes in metres
    lo, hi = obj.mesh.vertices.min(0), obj.mesh.vertices.max(0)
    assert ((obj.keypoints >= lo - 1e-6) & (obj.keypoints <= hi + 1e-6)).all()  # keypoints lie on the mesh box


def test_user_object_with_obj_mesh(tmp_path):
    (tmp_path / "tetra.obj").write_text("v 0 0 0\nv 0.2 0 0\nv 0 0.2 0\nv 0 0 0.2\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    (tmp_path / "tetra.toml").write_text('name = "tetra"\nmesh = "tetra.obj"\n[keypoints]\n'
                                         'names = ["a", "b", "c", "d"]\n'
                                         'points = [[0,0,0],[0.2,0,0],[0,0.2,0],[0,0,0.2]]\n')
    obj = load_object(tmp_path / "tetra.toml")
    assert obj.name == "tetra" and len(obj.mesh.faces) == 4


@pytest.mark.parametrize("text,field", [
    ('name = "x"\n', "missing field 'keypoints'"),
    ('name = "x"\n[keypoints]\nnames = ["a"]\n', "[keypoints]: missing field 'points'"),
    ('name = "x"\n[keypoints]\nnames = ["a", "b"]\npoints = [[0, 0, 0]]\n[[parts]]\ncenter=[0,0,0]\nsize=[1,1,1]\n',
     "'keypoints.names' has 2 names for 1 points"),
    ('name = "x"\n[keypoints]\nnames = ["a"]\npoints = [[0, 0]]\n', "'keypoints.points' must be a list of [x, y, z]"),
    ('name = "x"\n[keypoints]\nnames = ["a"]\npoints = [[0, 0, 0]]\n[[parts]]\ncenter = [0, 0, 0]\n', "[[parts]] #1: missing field 'size'"),
    ('name = \n', "not valid TOML"),
    ('name = "x"\n[views]\nazimuth_deg = [10, -10]\n[keypoints]\nnames = ["a"]\npoints = [[0, 0, 0]]\n'
     '[[parts]]\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\n', "'views.azimuth_deg'"),
    ('name = "x"\n[tracking]\nin_view_points = 2\n[keypoints]\nnames = ["a"]\npoints = [[0, 0, 0]]\n'
     '[[parts]]\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\n', "'tracking.in_view_points'"),
    ('name = "x"\n[tracking]\nin_view_points = "4"\n[keypoints]\nnames = ["a"]\npoints = [[0, 0, 0]]\n'
     '[[parts]]\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\n', "'tracking.in_view_points'"),
    ('name = "x"\n[tracking]\nhand_over = -1\n[keypoints]\nnames = ["a"]\npoints = [[0, 0, 0]]\n'
     '[[parts]]\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\n', "'tracking.hand_over'"),
    ('name = "x"\ntracking = 3\n[keypoints]\nnames = ["a"]\npoints = [[0, 0, 0]]\n'
     '[[parts]]\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\n', "'tracking.in_view_points'"),
])
def test_malformed_object_names_the_field(tmp_path, text, field):
    """The message names the field as the file spells it, quoted ('points', not a word that holds it)."""
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(UserError, match=about(p, field)):
        load_object(p)


def test_background_pools_are_disjoint():
    train, test = backgrounds.pool("train"), backgrounds.pool("test")
    assert set(backgrounds.PHOTOS["train"]).isdisjoint(backgrounds.PHOTOS["test"])
    small = lambda im: __import__("cv2").resize(im, (16, 16)).astype(int)  # noqa: E731
    for a in train:
        for b in test:
            assert a.shape != b.shape or np.abs(small(a) - small(b)).mean() > 5


def test_render_ground_truth_matches_pixels():
    obj = load_object("chair")
    cam = Camera.from_fov(256, 256, 60)
    pose = Pose.look_at(obj.centre + np.array([0.9, -1.6, 0.9]), obj.centre)
    r = render(obj, cam, pose, np.random.default_rng(0))
    assert r.image.shape == (256, 256, 3) and r.image.dtype == np.uint8
    assert r.visible_fraction == 1.0 and r.in_image.all()
    assert np.allclose(r.keypoints, project(cam, pose, obj.keypoints))
    assert 0.03 < r.mask.mean() < 0.6
    # the seat corners are on the object: the mask is set within 2 px of each
    for x, y in r.keypoints[4:8]:
        xi, yi = int(round(x)), int(round(y))
        assert r.mask[max(yi - 2, 0):yi + 3, max(xi - 2, 0):xi + 3].any()
    # same seed, same image
    again = render(obj, cam, pose, np.random.default_rng(0))
    assert np.array_equal(r.image, again.image)


def test_render_close_up_clips_and_reports_visibility():
    obj = load_object("chair")
    cam = Camera.from_fov(320, 240, 60)
    pose = Pose.look_at(obj.keypoints[5] + np.array([0.1, -0.25, 0.15]), obj.keypoints[5])
    r = render(obj, cam, pose, np.random.default_rng(1))
    assert r.visible_fraction < 0.6 and not r.in_image.all()
    assert r.mask.mean() > 0.05


def test_viewing_envelope_bounds_training_views():
    from oovpipe.synth.views import full_view_camera, random_viewpoint

    obj = load_object("chair")
    assert obj.view_azimuth_deg == (-90.0, 90.0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        eye = random_viewpoint(obj, rng, full_view_camera()).camera_centre() - obj.centre
        assert eye[1] < 0.05 * obj.diameter  # in front of the chair (-y), never behind it


def test_close_range_views_see_part_of_the_object():
    from oovpipe.synth.views import make_view, render_full_views

    obj = load_object("chair")
    views = render_full_views(obj, 6, 2, close_fraction=0.5)
    assert [v.close for v in views] == [True] * 3 + [False] * 3
    for v in views[:3]:
        assert v.pose.apply(obj.keypoints)[:, 2].min() > 0  # every point in front of the camera
    vis = [make_view(views, i, 64, np.random.default_rng(i), "train").visible_fraction for i in range(6)]
    assert min(vis[:3]) < 0.9  # a close-up leaves points out of view without any zoom


def test_keyboard_key_field_tells_its_parts_apart():
    """The keyboard's key texture is one picture of a layout, not a tiling: its left and right
    halves (main block vs keypad) and front and back rows differ."""
    from oovpipe.objects.textures import DENSITY, texture

    g = texture("keys")[..., 0]
    w = int(0.43 * DENSITY["keys"])
    rows = int(0.12 * DENSITY["keys"])
    left, right = g[:rows, : w // 2], g[:rows, w - w // 2 : w]
    assert np.abs(left - right[:, ::-1]).mean() > 0.05       # not mirror-symmetric
    assert np.abs(g[:rows] - g[:rows][::-1]).mean() > 0.05    # front and back rows differ
    assert 0.2 < (g[:rows, :w] < 0.5).mean() < 0.9            # mostly keys, with gaps between them


def test_view_cache_key_follows_the_object_appearance(tmp_path):
    """A changed colour or texture gives a new cache key, so no training reads stale renders."""
    import dataclasses

    from oovpipe.nn.dataset import appearance_key

    chair = load_object("chair")
    assert appearance_key(chair) == appearance_key(load_object("chair"))
    assert appearance_key(chair) != appearance_key(load_object("screen"))
    recoloured = dataclasses.replace(chair, mesh=dataclasses.replace(chair.mesh, colors=chair.mesh.colors // 2))
    assert appearance_key(recoloured) != appearance_key(chair)


def test_close_distance_moves_the_close_ups_and_keys_the_cache(tmp_path, monkeypatch):
    """``--close-distance`` puts the close-up cameras nearer (less of the object in view) and its
    renders land in their own cache file, so a run with the default range never reads them."""
    from oovpipe.nn import dataset
    from oovpipe.synth.views import CLOSE_DISTANCE, close_viewpoint, full_view_camera

    obj = load_object("chair")
    cam = full_view_camera()

    def visible(distance):
        rng = np.random.default_rng(0)
        return np.mean([visible_fraction(project(cam, close_viewpoint(obj, rng, distance), obj.keypoints), 320, 320)
                        for _ in range(200)])

    assert visible((0.3, 0.5)) < visible(CLOSE_DISTANCE) - 0.1
    monkeypatch.setattr(dataset, "CACHE_DIR", tmp_path)
    dataset.synth_full_views(obj, 2, 0, close_fraction=0.5)
    dataset.synth_full_views(obj, 2, 0, close_fraction=0.5, close_distance=(0.3, 0.5))
    names = sorted(p.name for p in tmp_path.glob("*.npz"))
    assert len(names) == 2 and any("-at0.3_0.5-" in n for n in names)


@pytest.mark.parametrize("path", sorted((ROOT / "models").glob("*.onnx")), ids=lambda p: p.stem)
def test_every_shipped_model_matches_its_object(path):
    """Each models/<object>_<name>.onnx is for the object its file name gives, with that object's
    keypoints now, and its outputs are one map per keypoint: a changed object definition must come
    with retrained models."""
    from oovpipe.heatmaps.onnx import OnnxHeatmapper
    from oovpipe.objects import load_object

    m = OnnxHeatmapper(path, threads=1)
    obj = load_object(path.stem.split("_")[0])
    m.check_object(obj, where=f"{path.name}'s object")
    x = np.zeros((1, 3, m.N, m.N), np.float32)
    assert m.run(x).shape[1] == len(obj.keypoints)
