import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from oovpipe.geometry import (
    Camera,
    Pose,
    apply_affine,
    average_quaternions,
    canvas_to_input,
    crop_affine,
    invert_affine,
    pose_error,
    project,
    scale_to_canvas,
    visible_fraction,
)

quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)
vec3 = st.lists(st.floats(-5, 5), min_size=3, max_size=3)


def pose_of(q, t):
    q = np.array(q) / np.linalg.norm(q)
    return Pose.from_quat(q, np.array(t))


@given(quats, vec3)
def test_quaternion_and_rotvec_round_trip(q, t):
    p = pose_of(q, t)
    assert np.allclose(Pose.from_quat(p.quat(), p.t).R, p.R, atol=1e-9)
    assert np.allclose(Pose.from_rotvec(p.rotvec(), p.t).R, p.R, atol=1e-9)
    assert p.quat()[3] >= 0


@given(quats)
def test_own_rotation_conversions_match_scipy(q):
    """The numpy conversions the tracker uses (no scipy call per frame) agree with scipy's, also at
    the half turns, where Shepperd's method picks another component to divide by."""
    q = np.array(q) / np.linalg.norm(q)
    R = Rotation.from_quat(q).as_matrix()
    assert np.allclose(Pose.from_quat(q, np.zeros(3)).R, R, atol=1e-12)
    ours, theirs = Pose(R, np.zeros(3)).quat(), Rotation.from_matrix(R).as_quat()
    assert np.allclose(ours, theirs if theirs[3] >= 0 else -theirs, atol=1e-9)
    v = Rotation.from_quat(q).as_rotvec()
    assert np.allclose(Pose.from_rotvec(v, np.zeros(3)).R, R, atol=1e-9)
    for half_turn in (np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])):
        assert np.allclose(Pose.from_quat(Pose(half_turn, np.zeros(3)).quat(), np.zeros(3)).R, half_turn)


@given(quats, vec3, quats, vec3)
def test_compose_inverse(q1, t1, q2, t2):
    a, b = pose_of(q1, t1), pose_of(q2, t2)
    ident = a.compose(a.inverse())
    assert np.allclose(ident.R, np.eye(3), atol=1e-9) and np.allclose(ident.t, 0, atol=1e-9)
    pts = np.random.default_rng(0).normal(size=(5, 3))
    assert np.allclose(a.compose(b).apply(pts), a.apply(b.apply(pts)), atol=1e-9)


@given(st.floats(0.2, 1.0), st.sampled_from([64, 128, 256]), st.sampled_from([32, 64, 128, 256]),
       st.lists(st.floats(-300, 300), min_size=2, max_size=2))
def test_label_scaling_round_trip_and_centre(s, N, M, p):
    p = np.array([p])
    assert np.allclose(canvas_to_input(scale_to_canvas(p, s, N, M), s, N, M), p, atol=1e-9)
    centre = np.array([[(N - 1) / 2, (N - 1) / 2]])
    assert np.allclose(scale_to_canvas(centre, s, N, M), (M - 1) / 2)   # the centre stays the centre
    # the input's edges land at s-scaled edges on the canvas (eq. 2)
    edge = scale_to_canvas(np.array([[-0.5, -0.5]]), s, N, M) + 0.5
    assert np.allclose(edge, (M - s * M) / 2)


@given(st.floats(-200, 200), st.floats(-200, 200), st.floats(50, 500), st.floats(-180, 180))
def test_crop_affine_inverse(cx, cy, size, ang):
    A = crop_affine(np.array([cx, cy]), size, 128, ang)
    pts = np.random.default_rng(1).uniform(-300, 300, (6, 2))
    assert np.allclose(apply_affine(invert_affine(A), apply_affine(A, pts)), pts, atol=1e-6)
    assert np.allclose(apply_affine(A, np.array([[cx, cy]])), 63.5)


def test_visible_fraction_rules():
    sq = np.array([[10, 10], [50, 10], [50, 50], [10, 50]], float)
    assert visible_fraction(sq, 100, 100) == 1.0
    assert visible_fraction(sq + 200, 100, 100) == 0.0
    half = sq + [29.5 + 0.5, 0]  # x from 40 to 80 ... shift so the right half leaves a 60-wide image
    v = visible_fraction(half, 60, 100)
    assert abs(v - (59.5 - 40) / 40) < 1e-6


@settings(max_examples=30)
@given(st.floats(0.0, 60.0))
def test_visible_fraction_decreases_as_points_leave(shift):
    sq = np.array([[10, 10], [50, 10], [50, 50], [10, 50]], float)
    assert visible_fraction(sq + [shift, 0], 64, 64) >= visible_fraction(sq + [shift + 5, 0], 64, 64) - 1e-9


@given(quats, st.floats(0.01, 0.3))
def test_weighted_quaternion_average(q, spread):
    rng = np.random.default_rng(3)
    q = np.array(q) / np.linalg.norm(q)
    base = Rotation.from_quat(q)
    # symmetric perturbations around base, half with flipped sign: the mean is base
    d = rng.normal(0, spread, (20, 3))
    qs = np.concatenate([(Rotation.from_rotvec(d) * base).as_quat(), (Rotation.from_rotvec(-d) * base).as_quat()])
    qs[::3] *= -1
    avg = average_quaternions(qs)
    assert abs(abs(np.dot(avg, base.as_quat())) - 1) < 1e-6
    # weights pick the heavy one
    other = (Rotation.from_rotvec([0.5, 0, 0]) * base).as_quat()
    avg = average_quaternions(np.stack([base.as_quat(), other]), np.array([1.0, 1e-9]))
    assert abs(abs(np.dot(avg, base.as_quat())) - 1) < 1e-6


def test_pose_error_units():
    cam = Camera.from_fov(640, 480, 60)
    pts = np.random.default_rng(0).normal(0, 0.2, (10, 3))
    gt = Pose(np.eye(3), np.array([0, 0, 2.0]))
    est = Pose(Rotation.from_rotvec([0, np.radians(3), 0]).as_matrix(), np.array([0.02, 0, 2.0]))
    e = pose_error(est, gt, cam, pts)
    assert abs(e.rot_deg - 3) < 1e-6 and abs(e.trans_m - 0.02) < 1e-9 and abs(e.trans_pct - 1.0) < 1e-6
    assert e.reproj_px > 1
    assert pose_error(gt, gt, cam, pts).reproj_px == 0


def test_look_at_projects_target_to_centre():
    cam = Camera.from_fov(640, 480, 60)
    pose = Pose.look_at(np.array([1.0, -2.0, 1.0]), np.array([0.0, 0.0, 0.4]))
    assert np.allclose(project(cam, pose, np.array([[0.0, 0.0, 0.4]])), [[319.5, 239.5]], atol=1e-6)
    assert np.isclose(np.linalg.det(pose.R), 1)
    # z up in the object appears up (negative image y) in the image
    up = project(cam, pose, np.array([[0.0, 0.0, 0.6]]))
    assert up[0, 1] < 239.5
