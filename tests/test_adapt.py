"""``oovpipe adapt`` (issue 37 item 2) on a box the test renders itself: a face the box's look
lacks is filled by a round from the frames it accepts, a frame its label-free check rejects adds
no label, each round's networks and report are written; and its bad input is one line, exit 2,
with nothing left behind. The track uses perfect heatmaps (``--preset oracle``, the poses the
renders were made at), so that the test is of the rounds and not of a 2-step network. No ViSP data."""

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from oovpipe.adapt import CheckConfig, check_frame, facet_tiles
from oovpipe.cli import app
from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose
from oovpipe.io.mcap_sink import RecordingWriter
from oovpipe.objects import load_object
from oovpipe.objects.bake_texture import bake, planar_facets, write_textured_object
from oovpipe.synth.render import RenderConfig, render

pytest.importorskip("torch")

FLAT = RenderConfig(ambient=(1.0, 1.0), diffuse=(0.0, 0.0), tint=0.0, noise_std=(0.0, 0.0), blur_prob=0.0)
CAM = Camera.from_fov(320, 240, 60.0)
BOX = """name = "box"
[keypoints]
names = ["a", "b", "c", "d", "e", "f", "g", "h"]
points = [[-0.05, -0.05, 0], [0.05, -0.05, 0], [0.05, 0.05, 0], [-0.05, 0.05, 0],
          [-0.05, -0.05, 0.1], [0.05, -0.05, 0.1], [0.05, 0.05, 0.1], [-0.05, 0.05, 0.1]]
[[parts]]
center = [0, 0, 0.05]
size = [0.1, 0.1, 0.1]
color = [255, 255, 255]
texture = "picture.png"
"""
CORRUPT = 5       # the recording's frame whose image is blanked: its pose is right, its pixels say nothing


def eye_pose(az_deg: float, el_deg: float, r: float = 0.3) -> Pose:
    az, el = np.radians(az_deg - 90), np.radians(el_deg)
    c = np.array([0, 0, 0.05])
    return Pose.look_at(c + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]), c)


def frames_of(obj, poses):
    black = np.zeros((240, 320, 3), np.uint8)
    return [Frame(i, i, render(obj, CAM, p, np.random.default_rng(i), FLAT, black).image, CAM, p)
            for i, p in enumerate(poses)]


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    """The box with its true picture; its look baked from views of its front half only (the back
    face lacks a picture); a recording that circles it (the back face in view), one frame blanked;
    and 2-step tiny s0.5 and s1 checkpoints of the box (the s1's views turned by up to 90 deg, its
    labels of sigma 3)."""
    from oovpipe.nn.train import TrainConfig, train

    d = tmp_path_factory.mktemp("adapt")
    rng = np.random.default_rng(3)
    pic = cv2.resize(rng.integers(0, 256, (6, 6, 3)).astype(np.uint8), (96, 96), interpolation=cv2.INTER_CUBIC)
    cv2.imwrite(str(d / "picture.png"), pic)
    (d / "box.toml").write_text(BOX)
    truth = load_object(d / "box.toml")
    front = frames_of(truth, [eye_pose(az, 35) for az in (-40, -15, 15, 40)])
    import tomllib
    write_textured_object(tomllib.loads(BOX), truth.mesh, bake(truth, front), d / "partial")
    poses = [eye_pose(az, 30) for az in range(-60, 240, 8)]
    with RecordingWriter(d / "video.mcap", {"object": "box"}, image_format="png") as w:
        w.calibration(CAM, 0)
        for f in frames_of(truth, poses):
            image = np.full_like(f.image, 128) if f.index == CORRUPT else f.image
            w.image(image, 1 + f.index * 33_000_000)
            w.pose(f.gt, 1 + f.index * 33_000_000)
    cfg = TrainConfig(object=str(d / "partial" / "box.toml"), config="tiny", steps=2, batch=2, full_views=10,
                      val_views=4, val_every=2, threads=1)
    train(cfg, d / "box_s0.5.pt", resume=False)
    train(replace(cfg, s=1.0, turn=90.0, sigma=3.0), d / "box_s1.pt", resume=False)   # its rounds train alike
    return d


def test_the_check_accepts_the_true_pose_and_rejects_a_turned_one(box):
    from oovpipe.heatmaps.oracle import OracleHeatmapper

    obj = load_object(box / "partial" / "box.toml")
    (f,) = frames_of(load_object(box / "box.toml"), [eye_pose(20, 30)])
    heat = OracleHeatmapper(obj, s=0.5)(f, None)
    ok = check_frame(f, heat, f.gt, obj)
    assert ok.accepted, ok
    turned = Pose(cv2.Rodrigues(np.array([0.0, np.radians(8), 0.0]))[0] @ f.gt.R, f.gt.t)
    bad = check_frame(f, heat, turned, obj)
    assert not bad.accepted and bad.edges < ok.edges, bad
    assert not check_frame(f, heat, f.gt, obj, CheckConfig(min_edges=1.01)).accepted


def run_adapt(box, out, *extra):
    return CliRunner().invoke(app, ["adapt", str(box / "video.mcap"), "--object", str(box / "partial" / "box.toml"),
                                    "--frames", "0-37", "--net", str(box / "box_s0.5.pt"), "--out", str(out),
                                    "--preset", "oracle", "--rounds", "1", "--steps", "2", "--threads", "1",
                                    *extra])


def test_a_round_fills_the_missing_face_and_labels_only_accepted_frames(box, tmp_path):
    out = tmp_path / "adapt"
    r = run_adapt(box, out)
    assert r.exit_code == 0, r.output
    rd = out / "round1"
    checks = {c["frame"]: c for c in json.loads((rd / "check.json").read_text())}
    assert sorted(checks) == list(range(38))
    assert not checks[CORRUPT]["accepted"] and checks[CORRUPT]["why"].startswith("edges")
    accepted = [k for k, c in checks.items() if c["accepted"]]
    assert len(accepted) >= 30, checks
    coco = json.loads((rd / "pseudo.json").read_text())
    named = sorted(int(im["file_name"].rsplit("_", 1)[1].split(".")[0]) for im in coco["images"])
    assert named == sorted(accepted) and CORRUPT not in named
    train = json.loads((rd / "train.json").read_text())   # what the round trained on, read after its rename
    assert len(train["images"]) == len(accepted)
    assert all((rd / im["file_name"]).is_file() for im in train["images"]), train["images"][:2]
    # the face the partial look lacked now shows the true picture; the others kept theirs
    truth, partial = load_object(box / "box.toml"), load_object(box / "partial" / "box.toml")
    after = load_object(rd / "object" / "box.toml")
    facets = planar_facets(truth.mesh)
    t, p, a = (facet_tiles(o, facets, 64) @ [0.299, 0.587, 0.114] for o in (truth, partial, after))
    lacking = [i for i in range(len(facets)) if p[i].std() < 3]
    assert lacking, "the partial look must lack a face for this test"
    report = json.loads((out / "report.json").read_text())["rounds"][0]
    filled = report["faces_filled"]
    assert report["accepted"] == len(accepted) and sorted(map(int, report["faces_lacking"])) == lacking
    assert filled and set(filled) < set(lacking), "the video shows a lacking face (not the bottom: it looks from above)"
    for i in range(len(facets)):
        if i in filled or i not in lacking:
            corr = np.corrcoef(t[i].ravel(), a[i].ravel())[0, 1]
            assert corr > 0.8, f"face {i}: the look after the round correlates {corr:.2f} with the truth"
        if i not in filled:
            assert np.abs(a[i] - p[i]).mean() < 2, f"face {i} was not filled and must keep its look"
    assert (rd / "look-before.png").is_file() and (rd / "look-after.png").is_file()
    # the round's network is exported with the box's keypoints, and the next round could track with it
    from oovpipe.models import read_metadata

    assert json.loads(read_metadata(rd / "box_renet_s0.5.onnx")["keypoint_names"]) == list(truth.keypoint_names)
    assert "val" in report and not list(out.glob(".*part"))


def test_both_networks_are_adapted(box, tmp_path):
    """An s0.5 and an s1 given: the track composes them (2-step networks accept few frames, so the
    user's labels carry the fine-tunes), and each is fine-tuned and exported at its own s."""
    out, labels = tmp_path / "adapt", tmp_path / "labels.json"
    r = CliRunner().invoke(app, ["label", "--from-poses", str(box / "video.mcap"), "--object",
                                 str(box / "partial" / "box.toml"), "--frames", "0-9", "--out", str(labels)])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(app, ["adapt", str(box / "video.mcap"), "--object", str(box / "partial" / "box.toml"),
                                 "--frames", "30-37", "--net", str(box / "box_s0.5.pt"), "--net", str(box / "box_s1.pt"),
                                 "--labels", str(labels), "--out", str(out), "--rounds", "1", "--steps", "2",
                                 "--threads", "1", "--no-bake"])
    assert r.exit_code == 0, r.output
    from oovpipe.models import read_metadata

    rd = out / "round1"
    made = {(m["s"], m["turn"], float(m["sigma"])) for m in map(read_metadata, rd.glob("*.onnx"))}
    assert made == {("0.5", "30.0", 4.0 * 64 / 128), ("1.0", "90.0", 3.0 * 64 / 128)}   # the tiny config's N = 64
    report = json.loads((out / "report.json").read_text())["rounds"][0]
    assert set(report["val"]) == {"box_renet_s0.5", "box_renet_s1"} and not (rd / "object").exists()
    assert sorted(p.name for p in (out / "start").glob("*.onnx")) == ["box_s0.5.onnx", "box_s1.onnx"]


@pytest.mark.parametrize("case", ["no-frames", "model-of-another-object", "recording-of-another-object",
                                  "missing-labels", "not-a-network"])
def test_bad_input_is_one_line_and_leaves_nothing(box, tmp_path, tiny_checkpoint, case):
    out = tmp_path / "adapt"
    (tmp_path / "net.onnx").write_bytes(b"not a network")
    args, want = {
        "no-frames": (["--frames", "40-50"], "none of --frames"),
        "model-of-another-object": (["--net", str(tiny_checkpoint)], "not the box keypoints"),
        "recording-of-another-object": (["--object", "cube"], "the recording is of 'box'"),
        "missing-labels": (["--labels", str(tmp_path / "none.json")], "no such file"),
        "not-a-network": (["--net", str(tmp_path / "net.onnx")], "not an ONNX model"),
    }[case]
    r = run_adapt(box, out, *args)
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and want in lines[0], r.output
    assert not out.exists() or not any(out.rglob("*")), sorted(out.rglob("*"))
