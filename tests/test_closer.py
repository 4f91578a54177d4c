"""The closer look (``pose/closer.py``): close-ups cut where a first pose puts each keypoint, the
in-view network's windowed peaks in them mapped back to the frame, and the pose solved again.

The "network" here reads real pixels: each keypoint is a dot of its own colour in the frame, and
the net puts a Gaussian at every dot of a keypoint's colour in the close-up it is given, so the
crops, the windows and the mapping back are what is tested."""

import json
import shutil

import cv2
import numpy as np
import pytest
from conftest import assert_one_line, oovpipe

from oovpipe.geometry import Camera, Pose, apply_affine, crop_affine, in_image, pose_error, project
from oovpipe.objects import load_object
from oovpipe.pose.closer import CloserConfig, look_closer

DOT = 5   # frame px: a keypoint's dot


def colour(k: int) -> tuple[int, int, int]:
    return (40 + 20 * (k % 10), 40 + 20 * (k // 10), 255)


class DotNet:
    """An in-view (s = 1) network on N x N inputs: map k holds a Gaussian at each dot of keypoint
    ``label[k]``'s colour, as high as the dot is large next to ``DOT`` (a larger dot is higher)."""

    s, N, M = 1.0, 64, 64

    def __init__(self, n: int, label=None):
        self.n, self.label = n, list(range(n)) if label is None else list(label)
        self.inputs = []

    def run(self, x: np.ndarray) -> np.ndarray:
        self.inputs.append(x)
        img = np.rint(x.transpose(0, 2, 3, 1) * 255).astype(int)
        yy, xx = np.mgrid[:self.M, :self.M]
        out = np.zeros((len(x), self.n, self.M, self.M), np.float32)
        for b in range(len(x)):
            for k in range(self.n):
                hit = (np.abs(img[b] - colour(self.label[k])) <= 3).all(-1).astype(np.uint8)
                count, labels, stats, centres = cv2.connectedComponentsWithStats(hit)
                for c in range(1, count):
                    height = min(1.0, 0.8 * np.sqrt(stats[c, cv2.CC_STAT_AREA] / stats[1:, cv2.CC_STAT_AREA].min()))
                    g = height * np.exp(-((xx - centres[c][0]) ** 2 + (yy - centres[c][1]) ** 2) / (2 * 2.0**2))
                    out[b, k] = np.maximum(out[b, k], g)
        return out


def scene(obj, distance: float):
    camera = Camera.from_fov(320, 240, 60.0)
    eye = obj.centre + distance * np.array([0.3, -0.9, 0.35]) / np.linalg.norm([0.3, -0.9, 0.35])
    truth = Pose.look_at(eye, obj.centre)
    uv = project(camera, truth, obj.keypoints)
    image = np.zeros((240, 320, 3), np.uint8)
    for k, p in enumerate(uv):
        cv2.circle(image, tuple(int(round(v * 16)) for v in p), DOT * 16, colour(k), -1, cv2.LINE_8, shift=4)
    return camera, truth, uv, image


def nudged(pose: Pose, deg: float, shift: float) -> Pose:
    turn = Pose.from_rotvec(np.radians(deg) * np.array([0.6, 0.0, 0.8]), np.array([shift, -shift, 0.0]))
    return turn.compose(pose)


def test_a_look_places_each_point_where_its_close_up_shows_it():
    """From a pose 1.5 deg off, the close-ups place every keypoint on its dot (within a pixel) and
    the pose comes back to within 0.3 deg; each close-up is a square of the frame's side over
    ``zoom``. A dot of keypoint 0's colour beside it, larger (a higher peak), outside the window:
    the window keeps the map to its own point; without one the look takes the other dot."""
    obj = load_object("chair")
    camera, truth, uv, image = scene(obj, 1.6)
    far = min(np.linalg.norm(uv[None] - uv[:, None], axis=-1)[np.triu_indices(len(uv), 1)])
    assert far > 3 * DOT   # the dots stand apart
    start = nudged(truth, 1.5, 0.01)
    assert pose_error(start, truth, camera, obj.keypoints).rot_deg > 1.0
    net = DotNet(len(obj.keypoints))
    look = look_closer(net, image, camera, obj, start)
    assert look.took and look.used == len(obj.keypoints)
    assert np.abs(look.points - uv).max() < 1.0
    assert pose_error(look.pose, truth, camera, obj.keypoints).rot_deg < 0.3
    assert net.inputs[0].shape == (len(obj.keypoints), 3, 64, 64)

    # a larger dot of keypoint 0's colour 22 px away, clear of the others, in keypoint 0's close-up
    for a in np.linspace(0, 2 * np.pi, 24, endpoint=False):
        spot = uv[0] + 22 * np.array([np.cos(a), np.sin(a)])
        if np.linalg.norm(uv - spot, axis=1).min() > 18 and (spot > 10).all() and spot[0] < 310 and spot[1] < 230:
            break
    else:
        pytest.fail("no room beside keypoint 0")
    cv2.circle(image, tuple(int(round(v)) for v in spot), 2 * DOT, colour(0), -1)
    held = look_closer(DotNet(len(obj.keypoints)), image, camera, obj, start)
    assert np.linalg.norm(held.points[0] - uv[0]) < 1.0
    lured = look_closer(DotNet(len(obj.keypoints)), image, camera, obj, start, cfg=CloserConfig(window=100.0))
    assert np.linalg.norm(lured.points[0] - spot) < 1.5


def test_a_twin_label_places_the_point_and_a_view_with_too_few_points_keeps_the_pose():
    """The chessboard's network labels a point by its twin's name where the picture says so: the
    close-up's map of the point or of its twin places it all the same. A view that holds fewer
    than ``min_points`` keypoints under the pose leaves the pose as it was, and runs no network."""
    obj = load_object("chessboard")
    camera, truth, uv, image = scene(obj, 0.42)
    start = nudged(truth, 1.0, 0.004)
    net = DotNet(len(obj.keypoints), label=obj.symmetry)   # map k shows the dot of k's twin
    look = look_closer(net, image, camera, obj, start)
    assert look.used == len(obj.keypoints) and np.abs(look.points - uv).max() < 1.0
    assert pose_error(look.pose, truth, camera, obj.keypoints).rot_deg < 0.5

    # a view (the network's N x N square) round keypoint 0 that holds 3 of the 9 keypoints
    cheb = np.sort(np.abs(uv - uv[0]).max(1))
    view = crop_affine(uv[0], cheb[2] + cheb[3], 64)
    assert in_image(apply_affine(view, project(camera, start, obj.keypoints)), 64, 64).sum() == 3
    idle = DotNet(len(obj.keypoints))
    kept = look_closer(idle, image, camera, obj, start, view)
    assert not kept.took and kept.pose is start and not idle.inputs


def test_compare_closer_adds_a_row_per_model_from_its_poses(tiny_model, tmp_path):
    """``compare --closer MODEL``: a ``+closer`` row per model, with the model's own views and
    failures (the look only moves a pose it has), cached like every row; an unknown model: one line."""
    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(tiny_model, models / "chair_s0.5.onnx")
    shutil.copy(tiny_model, models / "chair_s1.onnx")
    out = tmp_path / "cmp"
    args = ["compare", "s0.5", "--views", "7", "--no-references", "--closer", "s1", "--out", out, "--models", models]
    r = oovpipe(*args)
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "results.json").read_text())
    assert set(res["models"]) == {"s0.5", "s0.5+closer"}
    plain, closer = (np.load(out / f"poses-{n}-optimise.npz") for n in ("s0.5", "s0.5+closer"))
    assert np.array_equal(plain["ok"], closer["ok"])
    cached = (out / "poses-s0.5+closer-optimise.npz").stat().st_mtime_ns
    assert oovpipe(*args).returncode == 0
    assert (out / "poses-s0.5+closer-optimise.npz").stat().st_mtime_ns == cached
    assert_one_line(oovpipe(*args[:-4], "--closer", "s7", "--models", models), "s7")
