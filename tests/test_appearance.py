"""The appearance match's warped top view of a flat target stands in for rendering it at each pose:
the same scores within a few hundredths and the same choice among a target's shifts and twins."""

import cv2
import numpy as np
import pytest

from oovpipe.geometry import Camera, Pose
from oovpipe.objects import load_object
from oovpipe.pose import appearance
from oovpipe.pose.symmetry import twin
from oovpipe.synth.render import RenderConfig, render

CAM = Camera(np.array([[520.0, 0, 319.5], [0, 520.0, 255.5], [0, 0, 1]]), 640, 512)


def board_pose(turn_deg: float, t, tilt=(0.25, -0.15)) -> Pose:
    Rz = cv2.Rodrigues(np.array([0, 0, np.radians(turn_deg)]))[0]
    return Pose(cv2.Rodrigues(np.array([*tilt, 0.0]))[0] @ Rz @ np.diag([1.0, -1.0, -1.0]), np.array(t, float))


@pytest.fixture(scope="module")
def board():
    return load_object("chessboard")


def candidates(board, pose):
    q = board.target_square
    cands = [pose.compose(Pose(np.eye(3), np.array([dx * q, dy * q, 0.0]))) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]
    return cands + [twin(c, board) for c in cands]


@pytest.mark.parametrize("turn, t, A", [(30, (0.02, -0.01, 0.6), None), (250, (0.03, 0.02, 0.14), None),
                                        (100, (0.05, 0.02, 0.3), np.array([[0.5, 0, -80.0], [0, 0.5, -40.0]]))])
def test_the_warped_top_view_scores_as_the_render(board, turn, t, A):
    pose = board_pose(turn, t)
    img = render(board, CAM, pose, np.random.default_rng(turn), RenderConfig(noise_std=(2.0, 3.0)),
                 np.full((512, 640, 3), 50, np.uint8)).image
    if A is not None:   # a crop of the camera's view, as compare's views are
        img = cv2.warpAffine(img, A, (256, 256), flags=cv2.INTER_AREA)
    cands = candidates(board, pose)
    fast = appearance.appearance_scores(img, CAM, board, cands, A)
    g = appearance._Gray(img, CAM, A)
    slow = [g.ncc(*appearance._rendered(g, board, CAM, c)) for c in cands]
    assert np.abs(np.subtract(fast, slow)).max() < 0.03
    assert int(np.argmax(fast)) == int(np.argmax(slow)) == 4   # the pose itself, not a shift or a twin


def test_a_board_seen_from_behind_is_rendered(board):
    pose = board_pose(30, (0.02, -0.01, 0.6))
    behind = Pose(pose.R @ np.diag([1.0, -1.0, -1.0]), pose.t)   # the camera on the cardboard's side
    g = appearance._Gray(np.zeros((512, 640, 3), np.uint8), CAM, None)
    assert appearance.top_view(board) is not None
    assert appearance._warped(g, appearance.top_view(board), CAM, pose) is not None
    assert appearance._warped(g, appearance.top_view(board), CAM, behind) is None


def test_an_object_that_is_not_flat_has_no_top_view():
    assert appearance.top_view(load_object("chair")) is None
