"""PnP on a planar object (a user TOML: a flat plate with a 3 x 3 grid of keypoints on its top):
from perfect (oracle) heatmaps it recovers the pose in nearly every view of the paper's protocol,
also with most of the plate out of view, where OpenCV's RANSAC (EPnP samples, SQPnP) often fails."""

import cv2
import numpy as np
import pytest

from oovpipe.frame import Frame
from oovpipe.geometry import Pose, pose_error, project
from oovpipe.heatmaps.oracle import OracleHeatmapper
from oovpipe.objects import load_object
from oovpipe.pose.pnp import PnPConfig, PnPFromPeaks, pose_from_heatmaps
from oovpipe.pose.solvers import choose_planar, is_planar, solve_pnp
from oovpipe.synth.views import FullView, full_view_camera, random_viewpoint, sample_affine

PLATE = """
name = "plate"
[views]
azimuth_deg = [-180.0, 180.0]
elevation_deg = [3.0, 80.0]
[keypoints]
names = ["p00", "p01", "p02", "p10", "p11", "p12", "p20", "p21", "p22"]
points = [[-0.12, -0.08, 0.01], [0.0, -0.08, 0.01], [0.12, -0.08, 0.01],
          [-0.12, 0.0, 0.01], [0.0, 0.0, 0.01], [0.12, 0.0, 0.01],
          [-0.12, 0.08, 0.01], [0.0, 0.08, 0.01], [0.12, 0.08, 0.01]]
[[parts]]
name = "plate"
center = [0.0, 0.0, 0.005]
size = [0.3, 0.2, 0.01]
color = [200, 180, 120]
"""


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    p = tmp_path_factory.mktemp("plate") / "plate.toml"
    p.write_text(PLATE)
    return load_object(p)


def _views(obj, count, seed=0):
    """The paper's test views without pixels: a full view's pose and a random rotation, zoom and
    shift to 128 x 128, stratified over visibility 0.3-1.0 (as ``compare`` makes them)."""
    cam = full_view_camera()
    rng = np.random.default_rng(seed)
    img = np.zeros((cam.height, cam.width, 3), np.uint8)
    for i in range(count):
        pose = random_viewpoint(obj, rng, cam)
        full = FullView(img, img[..., 0], project(cam, pose, obj.keypoints), pose)
        A, vis = sample_affine(full, 128, rng, target_vis=0.35 + 0.1 * (i % 7), tries=200, tol=0.045)
        yield Frame(i, 0, img, cam, pose), A, vis


def _legacy(heat, camera, obj, cfg=PnPConfig()):
    """The PnP of before (OpenCV's RANSAC with SQPnP, then LM), for the comparison."""
    peaks, conf = heat.peaks()
    ok = conf >= cfg.min_confidence
    if ok.sum() < cfg.min_inliers:
        return None
    px = cfg.ransac_px / (heat.s * abs(heat.A[0, 0]) * heat.M / heat.N)
    pts3, pts2 = obj.keypoints[ok], peaks[ok].astype(np.float64)
    found, rvec, tvec, inl = cv2.solvePnPRansac(pts3, pts2, camera.K, None, iterationsCount=100, reprojectionError=px,
                                                confidence=0.999, flags=cv2.SOLVEPNP_SQPNP)
    if not found or inl is None or len(inl) < cfg.min_inliers:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(pts3[inl.ravel()], pts2[inl.ravel()], camera.K, None, rvec, tvec)
    pose = Pose.from_rotvec(rvec.ravel(), tvec.ravel())
    return None if (pose.apply(obj.keypoints)[:, 2] <= 0).any() else pose


def test_planar_pnp_recovers_the_pose_from_oracle_heatmaps(plate):
    assert is_planar(plate.keypoints)
    oracle = OracleHeatmapper(plate, s=0.5)
    new, old, vis = [], [], []
    for frame, A, v in _views(plate, 350):
        heat = oracle(frame, A)
        for out, pose in ((new, pose_from_heatmaps(heat, frame.camera, plate)[0]), (old, _legacy(heat, frame.camera, plate))):
            e = None if pose is None else pose_error(pose, frame.gt, frame.camera, plate.keypoints)
            out.append(e is not None and e.rot_deg < 5 and e.trans_pct < 5)
        vis.append(v)
    new, old, vis = np.array(new), np.array(old), np.array(vis)
    assert (vis < 0.6).mean() > 0.4   # most of the plate out of view in many of them
    # measured (350 views): 100% (100% below 0.6 visible) against 68.3% (59.3%) before
    assert new.mean() >= 0.98 and new[vis < 0.6].mean() >= 0.95, (new.mean(), new[vis < 0.6].mean())
    assert old.mean() < new.mean() - 0.15, (old.mean(), new.mean())


def test_is_planar_by_geometry_not_by_name():
    assert is_planar(load_object("keyboard").keypoints)
    assert not is_planar(load_object("chair").keypoints) and not is_planar(load_object("screen").keypoints)
    rng = np.random.default_rng(1)
    tilted = np.c_[rng.uniform(-1, 1, (8, 2)), np.zeros(8)] @ Pose.from_rotvec([0.4, -0.7, 0.2], np.zeros(3)).R.T + 5
    assert is_planar(tilted) and not is_planar(tilted + rng.normal(0, 0.01, tilted.shape))


def test_exact_points_of_a_plane_in_any_position(plate):
    """``solve_pnp`` on the exact projections of in-view points, also four with three on a line
    (IPPE's homography is undetermined there: P3P) and a plane not at z = 0."""
    cam = full_view_camera()
    rng = np.random.default_rng(2)
    for idx in ([0, 1, 2, 4], [2, 5, 8, 4], [0, 2, 6, 8], [0, 3, 4, 6, 7], list(range(9))):
        for _ in range(20):
            gt = random_viewpoint(plate, rng, cam)
            pose = solve_pnp(plate.keypoints[idx], project(cam, gt, plate.keypoints[idx]), cam.K)
            e = pose_error(pose, gt, cam, plate.keypoints)
            assert e.rot_deg < 1e-3 and e.trans_pct < 1e-3, (idx, e)


def test_the_previous_pose_breaks_a_planar_tie():
    """Two poses that fit about equally well: the nearer the previous one wins; without a
    previous pose, or when one fits clearly better, the better fit; a pose with a point behind
    the camera is out."""
    front = np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.0]])
    a = (np.eye(3), np.array([0.0, 0.0, 1.0]), 0.30)
    R_b = Pose.from_rotvec([0.5, 0.0, 0.0], np.zeros(3)).R
    b = (R_b, np.array([0.0, 0.0, 1.0]), 0.35)
    near_b = Pose(Pose.from_rotvec([0.45, 0.0, 0.0], np.zeros(3)).R, np.zeros(3))
    assert choose_planar([a, b], front, tie_px=0.2, prefer=near_b)[0] is R_b
    assert choose_planar([a, b], front, tie_px=0.2)[0] is a[0]
    assert choose_planar([a, b], front, tie_px=0.01, prefer=near_b)[0] is a[0]
    behind = (np.eye(3), np.array([0.0, 0.0, -1.0]), 0.1)
    assert choose_planar([behind, b], front, tie_px=0.01)[0] is R_b
    assert choose_planar([behind], front, tie_px=0.01) is None


def test_pnp_stage_tracks_the_plate(plate):
    """The ``pnp`` stage on oracle heatmaps of full frames: the previous pose keeps it on the
    right one of the plane's two poses."""
    stage = PnPFromPeaks()
    cam = full_view_camera()
    oracle = OracleHeatmapper(plate, s=0.5)
    stage.reset(cam, plate, None)
    rng = np.random.default_rng(3)
    eye = np.array([0.05, -0.45, 0.35])
    img = np.zeros((cam.height, cam.width, 3), np.uint8)
    for i in range(20):
        gt = Pose.look_at(eye + rng.normal(0, 0.01, 3) + [0.01 * i, 0, 0], np.zeros(3))
        est = stage(Frame(i, 0, img, cam, gt), oracle(Frame(i, 0, img, cam, gt)))
        e = pose_error(est.pose, gt, cam, plate.keypoints)
        assert e.rot_deg < 1 and e.trans_pct < 1, (i, e)


def test_the_ransac_memo_gives_the_same_pose_as_without_it():
    """``pose_from_pairs`` shares the samples' poses between the labellings it tries: a memo filled
    by other calls must not change a call's answer."""
    from oovpipe.pose.solvers import solve_pnp_ransac

    rng = np.random.default_rng(3)
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    pts3 = np.c_[rng.uniform(-0.1, 0.1, (9, 2)), np.zeros(9)]
    R = cv2.Rodrigues(np.array([0.3, -0.2, 0.1]))[0]
    t = np.array([0.01, -0.02, 0.5])
    pc = pts3 @ R.T + t
    pts2 = pc[:, :2] / pc[:, 2:] * 500 + [320, 240] + rng.normal(0, 0.3, (9, 2))
    pts2[2] += 40.0   # an outlier
    memo: dict = {}
    swapped = pts3[[8, 0, 4, 2, 1, 6, 5, 3, 7]]   # another labelling fills the memo first
    solve_pnp_ransac(swapped, pts2, K, 2.0, iterations=50, memo=memo)
    with_memo = solve_pnp_ransac(pts3, pts2, K, 2.0, iterations=50, memo=memo)
    alone = solve_pnp_ransac(pts3, pts2, K, 2.0, iterations=50)
    assert memo and with_memo is not None and alone is not None
    assert np.allclose(with_memo[0].R, alone[0].R) and np.allclose(with_memo[0].t, alone[0].t)
    assert list(with_memo[1]) == list(alone[1]) and 2 not in alone[1]


def test_batched_ippe_gives_opencvs_two_poses():
    """``_ippe_batch`` solves many 4-point samples as ``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE)``
    solves each (noisy points: the poses that fit them, not the true one)."""
    from oovpipe.pose.solvers import _ippe_batch

    rng = np.random.default_rng(1)
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    S = 50
    local2 = rng.uniform(-0.1, 0.1, (S, 4, 2))
    pts2 = np.empty((S, 4, 2))
    for s in range(S):
        R = cv2.Rodrigues(rng.normal(0, 0.5, 3))[0]
        pc = np.c_[local2[s], np.zeros(4)] @ R.T + [*rng.uniform(-0.05, 0.05, 2), rng.uniform(0.3, 1.0)]
        pts2[s] = pc[:, :2] / pc[:, 2:] @ K[:2, :2].T + K[:2, 2] + rng.normal(0, 2.0, (4, 2))
    Rb, tb = _ippe_batch(local2, pts2, K)
    for s in range(S):
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(np.c_[local2[s], np.zeros(4)], pts2[s], K, None, flags=cv2.SOLVEPNP_IPPE)
        assert n == 2
        for r, t in zip(rvecs, tvecs):
            gap = min(np.abs(cv2.Rodrigues(r)[0] - Rb[s, k]).max() + np.abs(t.ravel() - tb[s, k]).max() for k in range(2))
            assert gap < 1e-8
