"""Real-photo paths without real photos: the chessboard rendered through a distorting lens and
saved as JPEG photos with their calibration, then labelled, cut into views and compared."""

import json

import cv2
import numpy as np
import pytest
from conftest import ROOT, oovpipe

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, pose_error
from oovpipe.io.calibration import load_calibration, save_calibration
from oovpipe.io.photos import write_coco
from oovpipe.labels import coco_photos, label_folder
from oovpipe.objects import load_object
from oovpipe.synth.render import RenderConfig, render

K = np.array([[520.0, 0, 318.0], [0, 520.0, 246.0], [0, 0, 1]])
D = np.array([-0.28, 0.09, 0.001, -0.001, -0.02, 0.0, 0.0, -0.05])   # OpenCV's rational model, 8 coefficients
W, H = 640, 512


def distort_image(img: np.ndarray, camera: Camera) -> np.ndarray:
    """What the lens makes of a pinhole image: each raw pixel reads the pinhole image where its ray goes."""
    grid = np.stack(np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64)), -1).reshape(-1, 1, 2)
    und = cv2.undistortPoints(grid, camera.K, camera.distortion, P=camera.K).reshape(H, W, 2).astype(np.float32)
    return cv2.remap(img, und[..., 0], und[..., 1], cv2.INTER_LINEAR)


def board_pose(turn_deg: float, tilt: tuple[float, float], t: tuple[float, float, float]) -> Pose:
    Rz = cv2.Rodrigues(np.array([0, 0, np.radians(turn_deg)]))[0]
    Rt = cv2.Rodrigues(np.array([*tilt, 0.0]))[0]
    return Pose(Rt @ Rz @ np.diag([1.0, -1.0, -1.0]), np.array(t))


POSES = [board_pose(10, (0.2, -0.1), (0.12, 0.05, 0.6)), board_pose(170, (-0.3, 0.2), (-0.13, 0.04, 0.55)),
         board_pose(-80, (0.1, 0.35), (0.0, -0.1, 0.7)), board_pose(120, (0.0, 0.0), (0.08, 0.08, 0.65))]


@pytest.fixture(scope="module")
def photo_dir(tmp_path_factory):
    """Four JPEG 'photos' of the chessboard through a distorting lens, and their calibration."""
    d = tmp_path_factory.mktemp("photos")
    cam = Camera(K, W, H, D)
    board = load_object("chessboard")
    flat = RenderConfig(noise_std=(1.0, 2.0), blur_prob=0.0)
    for i, pose in enumerate(POSES):
        img = render(board, Camera(K, W, H), pose, np.random.default_rng(i), flat, np.full((H, W, 3), 40, np.uint8)).image
        gray = cv2.cvtColor(distort_image(img, cam), cv2.COLOR_RGB2GRAY)
        cv2.imwrite(str(d / f"photo{i:02d}.jpg"), gray, [cv2.IMWRITE_JPEG_QUALITY, 92])
    save_calibration(cam, d / "calibration.yaml")
    return d


def test_label_finds_the_board_and_its_pose_through_the_lens(photo_dir):
    cam = load_calibration(photo_dir / "calibration.yaml")
    assert cam.distortion is not None and len(cam.distortion) == 8
    board = load_object("chessboard")
    photos, missed = label_folder(photo_dir, cam, board)
    assert not missed and len(photos) == len(POSES)
    for ph, gt in zip(photos, POSES):
        e = pose_error(ph.pose, gt, Camera(K, W, H), board.keypoints)
        assert e.rot_deg < 0.3 and e.trans_pct < 0.5, ph.path.name       # turned every way, 180 deg included
        assert ph.residual_px < 0.5


def test_label_ignoring_the_distortion_is_worse(photo_dir):
    """The check that the lens matters: the same photos labelled as if pinhole fit their corners
    worse and land further from the truth."""
    board = load_object("chessboard")
    pinhole, _ = label_folder(photo_dir, Camera(K, W, H), board)
    lens, _ = label_folder(photo_dir, load_calibration(photo_dir / "calibration.yaml"), board)
    assert np.mean([p.residual_px for p in pinhole]) > 2 * np.mean([p.residual_px for p in lens])
    err = [[pose_error(p.pose, gt, Camera(K, W, H), board.keypoints).reproj_px for p, gt in zip(ps, POSES)]
           for ps in (pinhole, lens)]
    assert np.mean(err[0]) > 2 * np.mean(err[1])


def test_coco_labels_round_trip(photo_dir, tmp_path):
    cam = load_calibration(photo_dir / "calibration.yaml")
    board = load_object("chessboard")
    photos, _ = label_folder(photo_dir, cam, board)
    write_coco(photos, cam, board, tmp_path / "labels.json")
    data = json.loads((tmp_path / "labels.json").read_text())
    assert data["categories"][0]["keypoints"] == list(board.keypoint_names)
    again = coco_photos(tmp_path / "labels.json", cam, board)
    for a, b in zip(photos, again):
        assert pose_error(b.pose, a.pose, cam, board.keypoints).rot_deg < 0.01


def test_coco_labels_of_another_object_are_refused(photo_dir, tmp_path):
    cam = load_calibration(photo_dir / "calibration.yaml")
    board = load_object("chessboard")
    photos, _ = label_folder(photo_dir, cam, board)
    write_coco(photos, cam, board, tmp_path / "labels.json")
    data = json.loads((tmp_path / "labels.json").read_text())
    data["categories"][0]["keypoints"][0] = "elbow"
    (tmp_path / "labels.json").write_text(json.dumps(data))
    with pytest.raises(UserError, match="do not match the chessboard keypoints"):
        coco_photos(tmp_path / "labels.json", cam, board)


@pytest.mark.slow   # ~30 s: the untrained tiny model's peaks keep the planar RANSAC at its full count per view
def test_compare_on_photos_with_references(photo_dir, tmp_path, tiny_chessboard_model):
    out = tmp_path / "cmp"
    r = oovpipe("compare", tiny_chessboard_model, "--object", "chessboard", "--photos", photo_dir,
                "--calib", photo_dir / "calibration.yaml", "--views", 28, "--out", out)
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "results.json").read_text())
    rows = res["models"]
    assert set(rows) >= {"oracle_s0.5", "epnp-gt", "findchessboard-pnp"}
    assert res["views"] == 28 and len(res["bins"]) == 7
    assert np.mean([r["success"] for r in rows["oracle_s0.5"]["rows"]]) > 0.8    # perfect maps on real-style views
    assert (out / "plot.png").stat().st_size > 0


@pytest.mark.parametrize("case,match", [("empty", "no images"), ("size", "calibration is"), ("nocalib", "--calib")])
def test_bad_photo_input_is_one_line(photo_dir, tmp_path, tiny_chessboard_model, case, match):
    calib = photo_dir / "calibration.yaml"
    folder = photo_dir
    if case == "empty":
        folder = tmp_path / "empty"
        folder.mkdir()
    elif case == "size":
        folder = tmp_path / "small"
        folder.mkdir()
        cv2.imwrite(str(folder / "a.jpg"), np.zeros((100, 120, 3), np.uint8))
    args = ["compare", tiny_chessboard_model, "--object", "chessboard", "--photos", folder, "--views", 7,
            "--out", tmp_path / "cmp"] + ([] if case == "nocalib" else ["--calib", calib])
    r = oovpipe(*args)
    assert r.returncode == 2
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert len(lines) == 1 and match in lines[0], r.stderr


def test_label_cli_writes_coco_and_split(photo_dir, tmp_path):
    out = tmp_path / "labels.json"
    r = oovpipe("label", photo_dir, "--calib", photo_dir / "calibration.yaml", "--out", out, "--split", 0.75)
    assert r.returncode == 0, r.stderr
    train = json.loads((tmp_path / "labels-train.json").read_text())
    test = json.loads((tmp_path / "labels-test.json").read_text())
    assert len(train["images"]) == 3 and len(test["images"]) == 1
    names = {i["file_name"] for i in train["images"]} | {i["file_name"] for i in test["images"]}
    assert len(names) == 4


@pytest.mark.slow   # long tracking: 40 frames of 640x512, oracle and the shipped networks
def test_zoom_recording_has_exact_ground_truth_and_is_tracked(photo_dir, tmp_path):
    """A zoom into a photo: the corners found in its frames lie where each frame's own camera and
    pose put them, the visible fraction falls to about a quarter, and perfect heatmaps and the
    default networks track it."""
    from oovpipe.io.mcap_source import McapSource

    rec = tmp_path / "zoom.mcap"
    r = oovpipe("zoom", photo_dir / "photo00.jpg", "--calib", photo_dir / "calibration.yaml", "--out", rec,
                "--frames", 40)
    assert r.returncode == 0, r.stderr
    board = load_object("chessboard")
    grid = board.target_grid()
    frames = list(McapSource(rec))
    assert len(frames) == 40
    from oovpipe.geometry import project, visible_fraction
    vis = [visible_fraction(project(f.camera, f.gt, board.keypoints), f.camera.width, f.camera.height) for f in frames]
    assert vis[0] > 0.99 and 0.15 < vis[-1] < 0.35
    checked = 0
    for f in frames[::6]:
        ok, c = cv2.findChessboardCorners(cv2.cvtColor(f.image, cv2.COLOR_RGB2GRAY), (9, 6))
        if not ok:
            continue
        c = c.reshape(-1, 2)
        p = project(f.camera, f.gt, grid)
        assert min(np.abs(c - p).max(), np.abs(c[::-1] - p).max()) < 2.0 * f.camera.K[0, 0] / K[0, 0]
        checked += 1
    assert checked >= 2
    out = tmp_path / "summary.json"
    r = oovpipe("track", rec, "--oracle", "--no-log", "--summary-json", out)
    assert r.returncode == 0, r.stderr
    summary = json.loads(out.read_text())
    assert summary["all"]["tracked"] >= 0.95, summary["all"]
    # and by default, the shipped networks (under models/ of the repository, where track runs here):
    # into the close-up the board's own corners carry it
    r = oovpipe("track", rec, "--no-log", "--summary-json", out, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    summary = json.loads(out.read_text())
    assert summary["all"]["tracked"] >= 0.95, summary["all"]


def test_photos_recorded_with_their_targets_pose_are_tracked_jump_by_jump(photo_dir, tmp_path):
    """record --ground-truth labels each photo by its corners; track re-detects the board at every
    jump from one photo to the next (perfect heatmaps: every photo within 5 deg / 5%)."""
    rec = tmp_path / "photos.mcap"
    r = oovpipe("record", "--images", photo_dir, "--calib", photo_dir / "calibration.yaml", "--out", rec,
                "--object", "chessboard", "--ground-truth")
    assert r.returncode == 0, r.stderr
    assert f"{len(POSES)} with the target's pose" in r.stdout
    out = tmp_path / "summary.json"
    r = oovpipe("track", rec, "--oracle", "--no-log", "--summary-json", out)
    assert r.returncode == 0, r.stderr
    s = json.loads(out.read_text())["all"]
    assert s["frames"] == len(POSES) and s["tracked"] == 1.0, s
