"""The edge polish (``pose/edges.py``): a pose a few degrees off is brought back onto the image's
edges along the mesh; a fit that would turn too far, or an image without edges, leaves the pose."""

import numpy as np
import pytest

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, project, rotation_deg
from oovpipe.objects import load_object
from oovpipe.pose.edges import EdgeConfig, edge_polish, mesh_edges
from oovpipe.synth.render import render


def _scene():
    obj = load_object("cube")
    camera = Camera.from_fov(320, 240, 60)
    centre = obj.mesh.vertices.mean(0)
    pose = Pose.look_at(centre + [0.25, -0.3, 0.22], centre)
    image = render(obj, camera, pose, np.random.default_rng(0), background=np.full((240, 320, 3), 200, np.uint8)).image
    return obj, camera, pose, image


def _turned(obj, pose, deg, shift):
    w = np.array([0.3, -0.8, 0.5])
    R = Pose.from_rotvec(np.radians(deg) * w / np.linalg.norm(w), np.zeros(3)).R
    c = pose.apply(obj.mesh.vertices.mean(0)[None])[0]
    return Pose(R @ pose.R, R @ (pose.t - c) + c + shift)


def test_a_pose_degrees_off_comes_back_onto_the_edges():
    obj, camera, truth, image = _scene()
    start = _turned(obj, truth, 5.0, [0.002, -0.001, 0.003])
    fit = edge_polish(image, camera, obj, start)
    assert fit.used >= 16 and fit.pose is not start
    assert rotation_deg(fit.pose.R, truth.R) < 0.7, rotation_deg(fit.pose.R, truth.R)
    assert np.linalg.norm(fit.pose.t - truth.t) < 0.002
    # a textured mesh repeats its vertices along the seams: the same edges all the same
    edges, faces, angle = mesh_edges(obj.mesh)
    assert len(edges) == 18 and (angle >= 30).sum() == 12


def test_a_pose_twelve_degrees_off_comes_back_and_the_turn_limit_holds_it():
    # a view that cuts most of the object off leaves the networks this far off: the polish reaches it
    obj, camera, truth, image = _scene()
    start = _turned(obj, truth, 12.0, [0.002, -0.001, 0.003])
    assert rotation_deg(edge_polish(image, camera, obj, start).pose.R, truth.R) < 0.7
    assert edge_polish(image, camera, obj, start, EdgeConfig(max_turn_deg=10.0)).pose is start


def test_a_fit_that_moves_the_object_too_far_leaves_the_pose():
    # edges of a part in view hold the depth weakly: a fit that slides the object along it is refused
    obj, camera, truth, image = _scene()
    start = _turned(obj, truth, 3.0, [0.0, 0.0, 0.02])          # about 4% of the distance off
    assert np.linalg.norm(edge_polish(image, camera, obj, start).pose.t - truth.t) < 0.002
    assert edge_polish(image, camera, obj, start, EdgeConfig(max_shift=0.02)).pose is start


def test_no_edges_or_too_far_a_turn_leaves_the_pose():
    obj, camera, truth, image = _scene()
    start = _turned(obj, truth, 5.0, [0, 0, 0])
    blank = edge_polish(np.full_like(image, 200), camera, obj, start)
    assert blank.pose is start and blank.used == 0
    assert edge_polish(image, camera, obj, start, EdgeConfig(max_turn_deg=1.0)).pose is start


def test_the_object_asks_for_the_edge_step(tmp_path):
    from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter

    cube = load_object("cube")
    assert cube.edges and not load_object("chair").edges
    pf = ParticleFilter(ParticleConfig(particles=10))
    pf.reset(Camera.from_fov(320, 240), cube, None)
    # the edges first; the heatmaps' Newton polish after them, where they did not move the estimate
    assert [s.name for s in pf.steps][-3:] == ["edges", "polish", "pictures"]
    assert pf.steps[-2].unless_edged
    pf = ParticleFilter(ParticleConfig(particles=10, edges=False))
    pf.reset(Camera.from_fov(320, 240), cube, None)
    assert "edges" not in [s.name for s in pf.steps]
    assert not next(s for s in pf.steps if s.name == "polish").unless_edged
    text = (tmp_path / "c.toml")
    base = "name = \"box\"\n[keypoints]\nnames = [\"a\", \"b\", \"c\", \"d\"]\n" \
           "points = [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]\n[[parts]]\nname = \"b\"\n" \
           "center = [0.05, 0.05, 0.05]\nsize = [0.1, 0.1, 0.1]\n"
    text.write_text(base + "[tracking]\nedges = true\n")
    assert load_object(str(text)).edges
    text.write_text(base + "[tracking]\nedges = 1\n")
    with pytest.raises(UserError, match="tracking.edges"):
        load_object(str(text))


def test_the_newton_polish_stands_aside_where_the_edges_moved_the_estimate():
    from oovpipe.frame import Frame
    from oovpipe.heatmaps.base import Heatmaps, input_affine
    from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter
    from oovpipe.pose.steps import FrameContext
    from oovpipe.pose.steps.polish import Polish
    from oovpipe.synth.views import gaussian_heatmaps

    obj, camera, truth, image = _scene()
    A = input_affine(camera.width, camera.height, 128)
    h = Heatmaps(np.zeros((len(obj.keypoints), 128, 128), np.float32), 0.5, 128, A)
    heat = Heatmaps(gaussian_heatmaps(h.to_heatmap(project(camera, truth, obj.keypoints)), 128, 4.0), 0.5, 128, A)
    pf = ParticleFilter(ParticleConfig(particles=10))
    pf.reset(camera, obj, truth)
    start = _turned(obj, truth, 3.0, [0.0, 0.0, 0.0])
    out = {}
    for edged in (False, True):
        ctx = FrameContext(Frame(0, 0, image, camera), heat, False, edged=edged)
        out[edged] = Polish("always", unless_edged=True)(pf, ctx, start)
        assert ctx.polished != edged
    assert out[True] is None and rotation_deg(out[False].R, truth.R) < 1.0
