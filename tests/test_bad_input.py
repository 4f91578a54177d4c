"""Bad user files beyond calibrations (tests/test_calibration_input.py): object TOML and its mesh,
ONNX models, checkpoints, COCO JSON for training, capture sources, a recording without ground
truth. Each runs the command (in-process, ``conftest.oovpipe``; the real console script where OpenCV
writes to the process's stderr) and sees exit 2 and one line on stderr naming the file."""

import json

import cv2
import numpy as np
import pytest
from conftest import assert_one_line, console, oovpipe

from oovpipe.geometry import Camera
from oovpipe.io.calibration import save_calibration
from oovpipe.io.mcap_sink import RecordingWriter

KEYPOINTS = """[keypoints]
names = ["a", "b", "c", "d"]
points = [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]
"""
PART = """[[parts]]
center = [0, 0, 0.05]
size = [0.1, 0.1, 0.1]
"""
OBJECTS = {  # name: (TOML text, files beside it, what the line says)
    "garbage-glb": ('name = "x"\nmesh = "m.glb"\n' + KEYPOINTS, {"m.glb": b"glTF not really"}, "cannot read mesh"),
    "mesh-without-faces": ('name = "x"\nmesh = "m.obj"\n' + KEYPOINTS, {"m.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\n"},
                           "mesh has no faces"),
    "mesh-missing": ('name = "x"\nmesh = "gone.obj"\n' + KEYPOINTS, {}, "cannot read mesh"),
    "nan-keypoint": ('name = "x"\n[keypoints]\nnames = ["a", "b"]\npoints = [[0, 0, nan], [0, 0, 1]]\n' + PART, {},
                     "non-finite"),
    "inf-part-size": ('name = "x"\n' + KEYPOINTS + "[[parts]]\ncenter = [0, 0, 0]\nsize = [inf, 1, 1]\n", {},
                      "3 finite numbers"),
    "huge-mesh": ('name = "x"\nmesh = "m.obj"\n' + KEYPOINTS, {"m.obj": b"v 0 0 1e300\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"},
                  "reaches beyond 1000 m"),
    "huge-keypoint": ('name = "x"\n[keypoints]\nnames = ["a"]\npoints = [[0, 0, 1e300]]\n' + PART, {}, "beyond 1000 m"),
    "zero-size-parts": ('name = "x"\n' + KEYPOINTS + "[[parts]]\ncenter = [0, 0, 0]\nsize = [0, 0, 0]\n", {},
                        "non-finite or no extent"),
    "names-a-string": ('name = "x"\n[keypoints]\nnames = "ab"\npoints = [[0, 0, 0], [0, 0, 1]]\n' + PART, {},
                       "'keypoints.names' must be a list of strings"),
    "keypoints-a-number": ('name = "x"\nkeypoints = 5\n' + PART, {}, "'keypoints' must be a table"),
    "parts-a-number": ('name = "x"\nparts = 5\n' + KEYPOINTS, {}, "'parts' must be one or more [[parts]] tables"),
    "no-parts": ('name = "x"\nparts = []\n' + KEYPOINTS, {}, "'parts' must be one or more"),
    "views-a-number": ('name = "x"\nviews = 5\n' + KEYPOINTS + PART, {}, "'views' must be a table"),
    "mesh-a-number": ('name = "x"\nmesh = 5\n' + KEYPOINTS, {}, "field 'mesh' must be a file name"),
    "colour-out-of-range": ('name = "x"\n' + KEYPOINTS + PART + "color = [300, 0, 0]\n", {}, "colour 0-255"),
    "name-a-list": ("name = [1]\n" + KEYPOINTS + PART, {}, "field 'name' must be a string"),
    "not-utf8": (None, {}, "give a UTF-8 TOML file"),
}


@pytest.mark.parametrize("case", sorted(OBJECTS))
def test_bad_object_toml_or_mesh(case, tmp_path):
    text, files, message = OBJECTS[case]
    toml = tmp_path / f"{case}.toml"
    if text is None:
        toml.write_bytes(b"\xff\xfe name = 1")
    else:
        toml.write_text(text)
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    out = tmp_path / "o.mcap"
    named = {"garbage-glb": "m.glb", "mesh-without-faces": "m.obj", "mesh-missing": "gone.obj"}.get(case, toml)
    line = assert_one_line(oovpipe("synth", toml, "--out", out, "--frames", "2", "--width", "64", "--height", "48"),
                           named)
    assert message in line
    assert not out.exists() and not list(tmp_path.glob("*.part"))


def test_missing_object_file(tmp_path):
    line = assert_one_line(oovpipe("synth", tmp_path / "nope.toml", "--out", tmp_path / "o.mcap"), tmp_path / "nope.toml")
    assert "no such object file" in line


@pytest.fixture(scope="module")
def bad_models(tiny_model, tmp_path_factory):
    """ONNX files that are not models, or models whose metadata is absent or wrong."""
    onnx = pytest.importorskip("onnx")
    d = tmp_path_factory.mktemp("bad_models")
    (d / "garbage.onnx").write_bytes(b"not a protobuf at all")
    m = onnx.load(str(tiny_model))
    del m.metadata_props[:]
    onnx.save(m, str(d / "no-metadata.onnx"))
    for key, value in (("keypoint_names", "[not json"), ("s", "abc"), ("N", "32"), ("s", "nan")):
        m = onnx.load(str(tiny_model))
        for p in m.metadata_props:
            if p.key == key:
                p.value = value
        onnx.save(m, str(d / f"{key}-{value.strip('[')}.onnx".replace(" ", "_")))
    return d


@pytest.mark.parametrize("name,message", [
    ("garbage.onnx", "cannot load ONNX model"),
    ("no-metadata.onnx", "ONNX metadata lacks object, keypoint_names"),
    ("keypoint_names-not_json.onnx", "is not a JSON list of names"),
    ("s-abc.onnx", "must be 0 < s <= 1"),
    ("s-nan.onnx", "must be 0 < s <= 1"),
    ("N-32.onnx", "the network's input is [3, 64, 64], but its metadata says [3, 32, 32]"),
])
def test_bad_onnx_model(name, message, bad_models, tiny_rec):
    model = bad_models / name
    line = assert_one_line(oovpipe("track", tiny_rec, "--model", model, "--no-log", "--tracker", "pnp"), model)
    assert message in line


@pytest.mark.parametrize("content,message", [
    (b"garbage", "not an oovpipe checkpoint"),
    ("dict", "not an oovpipe checkpoint (no model, optimizer"),
])
def test_export_of_what_is_not_a_checkpoint(content, message, tmp_path):
    torch = pytest.importorskip("torch")
    ckpt = tmp_path / "bad.pt"
    if content == "dict":
        torch.save({"weights": torch.zeros(3)}, ckpt)
    else:
        ckpt.write_bytes(content)
    out = tmp_path / "m.onnx"
    line = assert_one_line(oovpipe("export", ckpt, out), ckpt)
    assert message in line
    assert not out.exists() and not list(tmp_path.glob("*.part*"))


def test_resume_from_what_is_not_a_checkpoint(tmp_path):
    """train resumes from --out when it exists: a file there that is not a checkpoint is named."""
    pytest.importorskip("torch")
    out = tmp_path / "c.pt"
    out.write_bytes(b"not a checkpoint")
    line = assert_one_line(oovpipe("train", "chair", "--config", "tiny", "--steps", "1", "--batch", "2",
                                   "--full-views", "10", "--threads", "1", "--out", out, cwd=tmp_path), out)
    assert "not an oovpipe checkpoint" in line and out.read_bytes() == b"not a checkpoint"


def test_init_from_where_no_weight_fits(tiny_checkpoint, tmp_path):
    """A ReNet's weights into an hourglass: no layer shares a name and a shape."""
    pytest.importorskip("torch")
    out = tmp_path / "hg.pt"
    line = assert_one_line(oovpipe("train", "chair", "--arch", "hourglass", "--config", "tiny", "--steps", "1",
                                   "--batch", "2", "--full-views", "10", "--threads", "1", "--out", out,
                                   "--init-from", tiny_checkpoint, cwd=tmp_path), tiny_checkpoint)
    assert "no weights fit this network" in line
    assert not out.exists()


def _coco(tmp_path, **change):
    from oovpipe.objects import load_object

    names = list(load_object("keyboard").keypoint_names)
    cv2.imwrite(str(tmp_path / "kb.png"), np.full((60, 80, 3), 90, np.uint8))
    data = {"images": [{"id": 1, "file_name": "kb.png", "width": 80, "height": 60}],
            "categories": [{"id": 1, "name": "keyboard", "keypoints": names}],
            "annotations": [{"id": 1, "image_id": 1, "category_id": 1,
                             "keypoints": [v for i in range(len(names)) for v in (5 + 5 * i, 30, 2)]}]}
    for k, v in change.items():
        if k == "file_name":
            data["images"][0]["file_name"] = v
        else:
            data["annotations"][0][k] = v
    path = tmp_path / "coco.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("case,message", [
    ("invalid-json", "not a COCO keypoints file"),
    ("missing-image", "cannot read image listed in"),
    ("partly-labelled", "no annotation has all 9 keypoints labelled"),
    ("unknown-category", "malformed annotation (KeyError: 7)"),
    ("short-keypoints", "malformed annotation"),
])
def test_bad_coco_for_training(case, message, tmp_path):
    pytest.importorskip("torch")
    if case == "invalid-json":
        coco = tmp_path / "coco.json"
        coco.write_text('{"images": [')
    elif case == "missing-image":
        coco = _coco(tmp_path, file_name="gone.png")
    elif case == "partly-labelled":
        coco = _coco(tmp_path, keypoints=[v for i in range(9) for v in (5 + 5 * i, 30, 0 if i == 3 else 2)])
    elif case == "unknown-category":
        coco = _coco(tmp_path, category_id=7)
    else:
        coco = _coco(tmp_path, keypoints=[1, 2])
    named = tmp_path / "gone.png" if case == "missing-image" else coco
    line = assert_one_line(oovpipe("train", "keyboard", "--config", "tiny", "--steps", "1", "--batch", "2",
                                   "--out", tmp_path / "x.pt", "--no-resume", "--data", coco, cwd=tmp_path), named)
    assert message in line


def _calibration(tmp_path, w=64, h=48):
    cal = tmp_path / "cal.yaml"
    save_calibration(Camera.from_fov(w, h), cal)
    return cal


@pytest.mark.parametrize("what,message", [("not-a-video", "cannot open camera or video"),
                                          ("no-such-video", "no such video file"),
                                          ("camera-index", "cannot open camera or video")])
def test_video_or_camera_that_does_not_open(what, message, tmp_path):
    """One line, no OpenCV warnings beside it (its backends each warn when they fail to open)."""
    video = tmp_path / "v.avi"
    if what == "not-a-video":
        video.write_bytes(b"RIFF but not really a video")
    source = ["--camera", "97"] if what == "camera-index" else ["--video", video]
    named = "camera 97" if what == "camera-index" else video
    out = tmp_path / "r.mcap"
    line = assert_one_line(console("record", *source, "--calib", _calibration(tmp_path), "--out", out), named)
    assert message in line
    assert not out.exists() and not list(tmp_path.glob("*.part"))
    line = assert_one_line(console("track", *source, "--calib", _calibration(tmp_path), "--object", "chair",
                                   "--oracle", "--no-log"), named)
    assert message in line


def test_unreadable_image_in_a_folder(tmp_path):
    d = tmp_path / "imgs"
    d.mkdir()
    cv2.imwrite(str(d / "a.png"), np.zeros((48, 64, 3), np.uint8))
    (d / "b.png").write_bytes(b"not a png")
    out = tmp_path / "r.mcap"
    line = assert_one_line(oovpipe("record", "--images", d, "--calib", _calibration(tmp_path), "--out", out), d / "b.png")
    assert "cannot read image" in line
    assert not out.exists() and not list(tmp_path.glob("*.part"))


def test_evaluate_heatmaps_on_a_recording_without_ground_truth(tiny_model, tmp_path):
    rec = tmp_path / "nogt.mcap"
    with RecordingWriter(rec, {"object": "chair"}) as w:
        w.calibration(Camera.from_fov(64, 48), 0)
        for i in range(3):
            w.image(np.zeros((48, 64, 3), np.uint8), i + 1)
    line = assert_one_line(oovpipe("evaluate-heatmaps", tiny_model, "--recording", rec), rec)
    assert "no ground-truth pose" in line
