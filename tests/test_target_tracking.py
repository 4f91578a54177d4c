"""A printed chessboard tracked through its close-ups: the heatmaps of a periodic pattern seen in
part cannot tell one square from the next, so the tracker follows the board's own corners from
frame to frame (``pose.target.corner_follow``) and a pose on them is not re-detected away."""

from itertools import islice
from pathlib import Path

import numpy as np
import pytest

from oovpipe.geometry import Pose
from oovpipe.heatmaps.switching import HeatmapperChoice
from oovpipe.io.mcap_source import McapSource
from oovpipe.objects import load_object
from oovpipe.pose.registry import make_stage
from oovpipe.pose.target import corner_follow
from oovpipe.tracking import run_track

ROOT = Path(__file__).resolve().parent.parent
REC = ROOT / "recordings" / "chessboard.mcap"


def close_ups(first: int = 145, last: int = 215) -> list:
    """The shipped approach's frames from ~0.55 of the board's keypoints in view down to ~0.15."""
    return list(islice(McapSource(REC), first, last))


@pytest.mark.slow   # long tracking: 70 frames through the shipped networks
def test_close_ups_of_the_board_are_tracked_by_default_from_a_known_start():
    frames = close_ups()
    obj = load_object("chessboard")
    heatmapper = HeatmapperChoice(threads=2).build(obj, models_dirs=[ROOT / "models"])   # the shipped networks
    results = run_track(frames, heatmapper, make_stage("particle"), obj, init="gt")
    vis = np.array([r.visible for r in results])
    assert vis.min() < 0.2 and vis.max() < 0.6          # the close-ups, where heatmaps alone lost the board
    tracked = np.mean([r.tracked for r in results])
    assert tracked >= 0.95, [(r.index, r.error) for r in results if not r.tracked][:5]
    # the board stays on its corners: no frame was re-detected from the heatmaps
    assert not any(r.reinit for r in results[1:])


def test_following_the_corners_keeps_the_square_a_shifted_estimate_would_take():
    """From the previous frame's pose the next frame's corners give its pose; started a square off
    (where a periodic pattern's heatmaps may put it) the same corners give a pose a square off."""
    frames = close_ups(180, 182)
    obj = load_object("chessboard")
    prev, frame = frames
    pose, used = corner_follow(frame.image, frame.camera, obj, prev.gt)
    assert used >= 6
    assert np.linalg.norm(pose.t - frame.gt.t) < 0.002
    shifted = prev.gt.compose(Pose(np.eye(3), np.array([obj.target_square, 0.0, 0.0])))
    off, used_off = corner_follow(frame.image, frame.camera, obj, shifted)
    assert used_off >= 6 and abs(np.linalg.norm(off.t - frame.gt.t) - obj.target_square) < 0.004
