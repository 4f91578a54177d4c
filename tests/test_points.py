"""Frame-to-frame points on the model's surface (``pose/points.py``, the filter's ``points`` step):
a near-frontal turn followed without drift, the step in the filter, its points in the Rerun log."""

import numpy as np
import pytest
from conftest import oovpipe, rerun_verify, rrd_rows
from scipy.spatial.transform import Rotation

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, rotation_deg
from oovpipe.objects import load_object, parse_object
from oovpipe.pose.points import follow_points, surface_points
from oovpipe.raster import flat, rasterise
from oovpipe.synth.sequence import synthesize

CAM = Camera(np.array([[547.7, 0, 338.7], [0, 542.1, 234.5], [0, 0, 1.0]]), 640, 480)   # ViSP's cube camera


@pytest.fixture(scope="module")
def cube():
    return load_object("cube")   # its look baked from real frames


def _turned(obj, yaw_deg: float) -> Pose:
    """The cube 0.35 m ahead, one face nearly towards the camera, turned ``yaw_deg`` about the
    camera's vertical axis (the turn its outline holds least)."""
    R = Rotation.from_euler("xyz", [190.0, yaw_deg, 0.0], degrees=True).as_matrix()
    return Pose(R, np.array([0.0, 0.0, 0.35]) - R @ obj.centre)


def _image(obj, pose: Pose) -> np.ndarray:
    face, uv, _ = rasterise(obj.mesh, CAM, pose)
    return flat(obj.mesh, face, uv, np.full((CAM.height, CAM.width, 3), 90, np.uint8))


def test_the_z_buffer_without_uvs_has_the_same_faces_and_depths(cube):
    pose = _turned(cube, 20.0)
    face, uv, depth = rasterise(cube.mesh, CAM, pose)
    f2, none, d2 = rasterise(cube.mesh, CAM, pose, with_uv=False)
    assert none is None and (face >= 0).sum() > 1000
    assert np.array_equal(face, f2) and np.array_equal(depth, d2)


def test_the_lifted_points_lie_on_the_mesh_under_their_pixels(cube):
    from oovpipe.geometry import project

    pose = _turned(cube, 8.0)
    gray = _image(cube, pose)[..., 1]
    px, pts = surface_points(gray, CAM, cube, pose)
    assert len(px) > 40
    assert np.abs(project(CAM, pose, pts) - px).max() < 1e-6
    lo, hi = cube.mesh.vertices.min(0), cube.mesh.vertices.max(0)
    assert (pts >= lo - 1e-6).all() and (pts <= hi + 1e-6).all()
    on_a_face = np.isclose(pts, lo, atol=1e-4) | np.isclose(pts, hi, atol=1e-4)
    assert on_a_face.any(1).all()          # each on the cube's surface, none inside it


def test_a_near_frontal_turn_is_followed_without_drift(cube):
    poses = [_turned(cube, a) for a in np.arange(0.0, 20.0, 1.0)]
    images = [_image(cube, p) for p in poses]
    est = poses[0]
    for k in range(1, len(poses)):
        fit = follow_points(images[k - 1], images[k], CAM, cube, est)
        assert fit.pose is not None and fit.kept.sum() >= 40, k
        est = fit.pose
    # 19 deg of turn, chained frame to frame from the first pose alone
    assert rotation_deg(est.R, poses[-1].R) < 1.5
    assert np.linalg.norm(est.t - poses[-1].t) < 0.003
    # with no texture there is nothing to follow: no pose, not a wrong one
    plain = parse_object({"name": "plain", "keypoints": {"names": ["a", "b", "c", "d"],
                                                         "points": [[0, 0, 0], [0.08, 0, 0], [0, 0.08, 0], [0, 0, 0.08]]},
                          "parts": [{"center": [0.04, 0.04, 0.04], "size": [0.08, 0.08, 0.08], "color": [180, 180, 180],
                                     "texture": "none"}]}, "plain")
    p0 = Pose(poses[0].R, np.array([0.0, 0.0, 0.35]) - poses[0].R @ plain.centre)
    p1 = Pose(poses[1].R, np.array([0.0, 0.0, 0.35]) - poses[1].R @ plain.centre)
    assert follow_points(_image(plain, p0), _image(plain, p1), CAM, plain, p0).pose is None


def test_a_turn_beyond_the_bound_is_refused(cube):
    a, b = _turned(cube, 0.0), _turned(cube, 6.0)
    from oovpipe.pose.points import PointsConfig

    assert follow_points(_image(cube, a), _image(cube, b), CAM, cube, a).pose is not None
    assert follow_points(_image(cube, a), _image(cube, b), CAM, cube, a, PointsConfig(max_turn_deg=3.0)).pose is None


def test_the_points_step_in_a_track_and_its_rerun_log(cube, tmp_path):
    rec = tmp_path / "cube.mcap"
    synthesize(cube, rec, frames=6, seed=2, width=320, height=240)
    rrd = tmp_path / "t.rrd"
    r = oovpipe("track", rec, "--oracle", "--set", "points=true", "--rrd", rrd, "--seed", "0")
    assert r.returncode == 0, r.stderr
    v = rerun_verify(rrd)
    assert v.returncode == 0, v.stderr
    rows = rrd_rows(rrd)
    # every frame after the first follows the last one's points (the first has none to follow)
    assert rows.get("/world/camera/image/points:Points2D") == 5, rows
    assert rows.get("/metrics/points/kept:Scalars") == rows.get("/metrics/points/followed:Scalars") == 5, rows


def test_the_toml_field(tmp_path):
    base = {"name": "p", "keypoints": {"names": ["a", "b", "c", "d"],
                                       "points": [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]},
            "parts": [{"center": [0.05, 0.05, 0.05], "size": [0.1, 0.1, 0.1], "color": [200, 100, 50]}]}
    assert parse_object({**base, "tracking": {"points": True}}, "p.toml").points
    assert not parse_object(base, "p.toml").points
    with pytest.raises(UserError, match="tracking.points"):
        parse_object({**base, "tracking": {"points": "yes"}}, "p.toml")
