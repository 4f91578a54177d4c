"""Real-pixel close-ups of any object from a recording frame with a pose (``zoom REC.mcap --frame k``),
and ``compare --photos REC.mcap`` on the views cut from a recording's frames."""

import json

import cv2
import numpy as np
import pytest
from conftest import assert_one_line, oovpipe

from oovpipe.geometry import project, visible_fraction
from oovpipe.io.mcap_source import McapSource
from oovpipe.objects import load_object
from oovpipe.synth.sequence import synthesize


@pytest.fixture(scope="module")
def chair_rec(tmp_path_factory):
    """Four frames of a synthetic chair approach at 320 x 240, with their poses."""
    out = tmp_path_factory.mktemp("zoomrec") / "chair4.mcap"
    synthesize(load_object("chair"), out, frames=4, seed=2, width=320, height=240)
    return out


def similarity(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """The 2x3 similarity (turn, scale, shift) that maps points ``a`` [n x 2] best onto ``b``, and
    its largest residual in px."""
    A, _ = cv2.estimateAffinePartial2D(a.astype(np.float32), b.astype(np.float32), method=cv2.LMEDS)
    return A, float(np.abs(a @ A[:, :2].T + A[:, 2] - b).max())


def test_zoom_into_a_recording_frame_keeps_the_ground_truth_on_the_pixels(chair_rec, tmp_path):
    """Every zoomed frame is a turned, scaled crop of the source frame: its own camera and pose
    project the keypoints where that crop takes the source frame's projections (a similarity, to
    a hundredth of a pixel), and the crop of the source frame's pixels is the frame's image (up
    to JPEG); the approach ends with about a quarter of the chair in view."""
    chair, k = load_object("chair"), 2
    out = tmp_path / "zoom.mcap"
    r = oovpipe("zoom", chair_rec, "--frame", k, "--out", out, "--frames", 12, "--towards", "seat_fl")
    assert r.returncode == 0, r.stderr
    src = list(McapSource(chair_rec))[k]
    p0 = project(src.camera, src.gt, chair.keypoints)
    frames = list(McapSource(out))
    assert len(frames) == 12 and McapSource(out).object_name == "chair"
    vis = [visible_fraction(project(f.camera, f.gt, chair.keypoints), f.camera.width, f.camera.height) for f in frames]
    assert vis[0] == pytest.approx(visible_fraction(p0, src.camera.width, src.camera.height), abs=0.02)
    assert 0.15 < vis[-1] < 0.35 and vis[-1] < vis[len(vis) // 2] < vis[0] + 1e-9
    zooms = []
    for f in frames:
        p = project(f.camera, f.gt, chair.keypoints)
        A, residual = similarity(p0, p)
        assert residual < 0.01
        zooms.append(np.hypot(*A[:, 0]))
        crop = cv2.warpAffine(src.image, A, (f.camera.width, f.camera.height), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)
        assert np.abs(crop.astype(float) - f.image).mean() < 6.0
    assert zooms[0] == pytest.approx(1.0, abs=1e-6) and zooms[-1] > 2.0
    # towards the front-left seat corner: the last frame's centre lies between the chair's centre and it
    last = frames[-1]
    p = project(last.camera, last.gt, chair.keypoints)
    c, seat = p.mean(0), p[chair.keypoint_names.index("seat_fl")]
    centre = np.array([(last.camera.width - 1) / 2, (last.camera.height - 1) / 2])
    assert np.linalg.norm(centre - seat) < np.linalg.norm(c - seat)


def test_zoom_into_a_recording_frame_refuses_bad_input(chair_rec, tmp_path):
    out = tmp_path / "z.mcap"
    r = oovpipe("zoom", chair_rec, "--frame", 99, "--out", out)
    assert "frame" in assert_one_line(r, chair_rec) and not out.exists()
    r = oovpipe("zoom", chair_rec, "--frame", 1, "--out", out, "--towards", "nose")
    assert "seat_fl" in assert_one_line(r, "nose") and not out.exists()
    r = oovpipe("zoom", chair_rec, "--frame", 1, "--out", out, "--object", "screen")
    assert_one_line(r, chair_rec, "chair") and not out.exists()


def test_compare_takes_a_recording_with_poses(chair_rec, tmp_path):
    """The paper's views cut from a recording's frames (visibility by the keypoints' hull): the
    shipped s0.5 and the reference rows report every bin."""
    out = tmp_path / "cmp"
    r = oovpipe("compare", "s0.5", "--object", "chair", "--photos", chair_rec, "--views", 14, "--out", out)
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "results.json").read_text())
    assert {"s0.5", "oracle_s0.5", "epnp-gt"} <= set(res["models"]) and res["views"] == 14
    for name, m in res["models"].items():
        assert [row["visible"] for row in m["rows"]] == res["bins"] and sum(row["views"] for row in m["rows"]) == 14
        assert all(row["views"] >= 1 for row in m["rows"]), (name, m["rows"])
    # the views' ground truth is consistent: perfect maps and EPnP on the true points recover it
    for ref in ("oracle_s0.5", "epnp-gt"):
        whole = [row for row in res["models"][ref]["rows"] if row["visible"] in ("0.8-0.9", "0.9-1.0")]
        assert all(row["success"] == 1.0 for row in whole), (ref, whole)
    # ... and the frames' pixels: the shipped network's poses from the views lie near it
    rows = res["models"]["s0.5"]["rows"]
    assert np.nanmedian([row["rot_deg"] for row in rows]) < 8 and np.nanmedian([row["trans_pct"] for row in rows]) < 7
    assert "oracle_s0.5" in r.stdout


def test_compare_on_some_frames_of_a_recording(chair_rec, tmp_path):
    """``--frames`` cuts the views from those frames alone (frames held apart from a training);
    a frame without a pose, or ``--frames`` without a recording, is one line."""
    from oovpipe.evaluate.compare import CompareConfig, photo_views

    obj = load_object("chair")
    views = {}
    for frames in ((0, 1), None):
        cfg = CompareConfig(models=(), object="chair", views=14, photos=chair_rec, frames=frames, out=tmp_path)
        views[frames] = photo_views(cfg, obj, 128)
    assert views[(0, 1)][1] != views[None][1]                 # a cache of its own
    tv_two, tv_all = views[(0, 1)][0], views[None][0]
    assert len(tv_two.images) == len(tv_all.images) == 14
    assert not np.array_equal(tv_two.images, tv_all.images)
    r = oovpipe("compare", "s0.5", "--photos", chair_rec, "--frames", "7", "--views", 14, "--out", tmp_path / "c")
    assert_one_line(r, "7")
    r = oovpipe("compare", "s0.5", "--frames", "0-1", "--views", 14, "--out", tmp_path / "d")
    assert_one_line(r, "--frames")


def test_compare_polishes_an_edged_object_on_its_edges(tmp_path):
    """``--polish`` for an object with ``[tracking] edges`` (and pictures, as the built-in cube): a
    ``MODEL+edges+pictures`` row beside each model's, its poses those of the model's row polished in
    each view on the image's edges (the view's own border no edge) and the cube's pictures: poses
    turned 4 deg off the truth come back within 1.5 deg in the views that hold most of the cube,
    and within 2 deg in a third of all the views."""
    from oovpipe.evaluate.compare import CompareConfig, _polished, photo_views, polish_name
    from oovpipe.geometry import Camera, Pose, rotation_deg
    from oovpipe.io.mcap_sink import RecordingWriter
    from oovpipe.synth.render import render

    cube = load_object("cube")
    rec, cam = tmp_path / "cube4.mcap", Camera.from_fov(320, 240, 60)
    centre = cube.mesh.vertices.mean(0)
    with RecordingWriter(rec, {"object": "cube"}, image_format="png") as w:   # 4 views of the whole cube
        w.calibration(cam, 0)
        for k, eye in enumerate(([0.25, -0.3, 0.22], [-0.3, -0.25, 0.2], [0.2, 0.28, 0.25], [-0.1, -0.35, 0.12])):
            pose = Pose.look_at(centre + eye, centre)
            bg = np.full((240, 320, 3), 190, np.uint8)
            w.image(render(cube, cam, pose, np.random.default_rng(k), background=bg).image, k * 10**8)
            w.pose(pose, k * 10**8)
    tv, _ = photo_views(CompareConfig(models=(), object="cube", views=28, photos=rec, out=tmp_path), cube, 128)
    V = len(tv.images)
    turn = Pose.from_rotvec(np.radians(4.0) * np.array([0.6, 0.0, 0.8]), np.zeros(3)).R
    truth = [tv.pose(i) for i in range(V)]
    plain = {"R": np.stack([turn @ p.R for p in truth]), "t": np.stack([p.t for p in truth]), "ok": np.ones(V, bool),
             "prior": np.zeros(V, bool), "ms_net": 0.0, "ms_stage": 0.0}
    edged = _polished(plain, tv, cube, 128)
    after = np.array([rotation_deg(edged["R"][i], truth[i].R) for i in range(V)])
    assert polish_name(cube) == "+edges+pictures" and polish_name(load_object("chair")) is None
    whole = tv.visible >= 0.9
    assert whole.sum() >= 3 and np.median(after[whole]) < 1.5, (after, tv.visible)
    assert (after < 2.0).sum() >= len(after) // 3, after
    out = tmp_path / "cmp"
    r = oovpipe("compare", "s0.5", "--photos", rec, "--views", 14, "--polish", "--out", out, "--no-references")
    assert r.returncode == 0, r.stderr
    assert set(json.loads((out / "results.json").read_text())["models"]) == {"s0.5", "s0.5+edges+pictures"}
