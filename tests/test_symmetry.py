"""A near-symmetric object (the chessboard turned by 180 degrees): twin-mixed heatmaps still give
the pose up to the symmetry, and the image tells the pose from its twin."""

import cv2
import numpy as np
import pytest

from oovpipe.errors import UserError
from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose, pose_error, project
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.heatmaps.oracle import OracleHeatmapper
from oovpipe.objects import load_object
from oovpipe.pose.pnp import PnPConfig, pose_from_heatmaps
from oovpipe.pose.symmetry import canonical, resolve_twin, symmetrized, twin
from oovpipe.synth.render import RenderConfig, render

CAM = Camera(np.array([[520.0, 0, 319.5], [0, 520.0, 255.5], [0, 0, 1]]), 640, 512)


def board_pose(turn_deg: float, tilt=(0.25, -0.15), t=(0.02, -0.01, 0.6)) -> Pose:
    Rz = cv2.Rodrigues(np.array([0, 0, np.radians(turn_deg)]))[0]
    return Pose(cv2.Rodrigues(np.array([*tilt, 0.0]))[0] @ Rz @ np.diag([1.0, -1.0, -1.0]), np.array(t))


@pytest.fixture(scope="module")
def board():
    return load_object("chessboard")


def test_the_twin_maps_every_keypoint_onto_its_partner(board):
    pose = board_pose(30)
    uv, uv_twin = project(CAM, pose, board.keypoints), project(CAM, twin(pose, board), board.keypoints)
    assert np.abs(uv_twin - uv[list(board.symmetry)]).max() < 1e-6
    assert pose_error(twin(twin(pose, board), board), pose, CAM, board.keypoints).rot_deg < 1e-6


def test_canonical_labels_put_the_first_paired_point_left_of_its_twin(board):
    for turn in (0, 60, 120, 180, 250, 320):
        kp = canonical(project(CAM, board_pose(turn), board.keypoints), board.symmetry)
        assert kp[0, 0] <= kp[8, 0]                 # tl left of br, whichever way the board lies


@pytest.mark.parametrize("turn", [15, 100, 200, 300])
def test_twin_mixed_maps_give_the_pose_and_the_image_the_twin(board, turn):
    """Half the pairs' maps drawn at their twins' places (as a network that cannot tell a board
    from its turned twin makes them): PnP over the pairs finds the pose up to the symmetry, and the
    render that matches the photo picks the right one of the two."""
    pose = board_pose(turn)
    img = render(board, CAM, pose, np.random.default_rng(turn), RenderConfig(noise_std=(2.0, 3.0)),
                 np.full((512, 640, 3), 50, np.uint8)).image
    frame = Frame(0, 0, img, CAM, pose)
    heat = OracleHeatmapper(board)(frame)
    maps = heat.maps.copy()
    for i in (0, 1):                         # tl and br, t and b swapped: half the board twin-labelled
        j = board.symmetry[i]
        maps[i], maps[j] = heat.maps[j], heat.maps[i]
    mixed = Heatmaps(maps, heat.s, heat.N, heat.A)
    found, _ = pose_from_heatmaps(mixed, CAM, board, PnPConfig(), image=img)
    assert found is not None
    e = pose_error(found, pose, CAM, board.keypoints)
    assert e.rot_deg < 2 and e.trans_pct < 2
    assert symmetrized(mixed, board).maps.shape == maps.shape
    # given its twin, the image turns it back
    back = resolve_twin(img, CAM, board, twin(found, board))
    assert pose_error(back, pose, CAM, board.keypoints).rot_deg < 2


def test_many_pairs_find_the_pose_from_the_surest_pairs_ways_alone():
    """The board with every inner corner a keypoint (27 pairs, 2^26 labellings): a third of the
    pairs drawn at their twins' places; the pose comes from the surest pairs' ways, the others
    labelled by it, in a bounded number of solves."""
    from conftest import ROOT

    from oovpipe.pose.solvers import solve_pnp_ransac
    from oovpipe.pose.symmetry import EXHAUSTIVE_WAYS, pose_from_pairs

    board = load_object(ROOT / "recipes" / "chessboard_corners.toml")
    pose = board_pose(100)
    heat = OracleHeatmapper(board)(Frame(0, 0, np.zeros((512, 640, 3), np.uint8), CAM, pose))
    maps = heat.maps.copy()
    for i in range(0, 27, 3):
        j = board.symmetry[i]
        maps[i], maps[j] = heat.maps[j], heat.maps[i]
    mixed = symmetrized(Heatmaps(maps, heat.s, heat.N, heat.A), board)
    calls = []

    def solve(p3, p2):
        calls.append((p3, p2))
        found = solve_pnp_ransac(p3, p2, CAM.K, 4.0, front=board.keypoints)
        return None if found is None else found[0]

    found = pose_from_pairs(mixed, CAM, board, 0.3, solve)
    assert found is not None and len(calls) <= 2 * EXHAUSTIVE_WAYS
    if pose_error(found, pose, CAM, board.keypoints).rot_deg > 90:
        found = twin(found, board)
    e = pose_error(found, pose, CAM, board.keypoints)
    assert e.rot_deg < 1 and e.trans_pct < 1
    # the right ways of the surest pairs labelled the others: a solve on every corner had at least 40
    # of the 54 peaks under their own corners, for the pose or its twin (the pairs' ways ignored,
    # 27 at most; the rest of the 54 lie off both labellings, and the solve takes them as outliers)
    def right(p3, p2):
        return max((np.abs(project(CAM, q, p3) - p2).max(1) < 2.0).sum() for q in (pose, twin(pose, board)))

    assert max(right(p3, p2) for p3, p2 in calls if len(p3) == 54) >= 40


def test_symmetric_names_must_pair_both_ways(tmp_path):
    (tmp_path / "x.toml").write_text('name = "x"\n[keypoints]\nnames = ["a", "b", "c"]\n'
                                     'points = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\nsymmetric = ["b", "c", "a"]\n'
                                     '[[parts]]\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\n')
    with pytest.raises(UserError, match="both ways"):
        load_object(tmp_path / "x.toml")
