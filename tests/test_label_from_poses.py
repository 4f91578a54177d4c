"""``oovpipe label --from-poses REC``: a recording's frames with poses as COCO keypoints (every
keypoint, in view or not) with the frames as PNGs, read back as training data reads them."""

import cv2
import numpy as np
from typer.testing import CliRunner

from oovpipe.cli import app
from oovpipe.geometry import project
from oovpipe.io.mcap_source import McapSource
from oovpipe.io.photos import coco_annotations
from oovpipe.objects import load_object

runner = CliRunner()


def test_label_from_poses_writes_frames_and_every_keypoint(tiny_rec, tmp_path):
    out = tmp_path / "labels" / "chair.json"
    r = runner.invoke(app, ["label", "--from-poses", str(tiny_rec), "--frames", "2-5,8", "--out", str(out)])
    assert r.exit_code == 0, r.output
    obj = load_object("chair")
    frames = {f.index: f for f in McapSource(tiny_rec)}
    anns = list(coco_annotations(out, obj))
    assert [p.name for p, _ in anns] == [f"frame_{k:06d}.png" for k in (2, 3, 4, 5, 8)]
    for (png, kp), k in zip(anns, (2, 3, 4, 5, 8)):
        f = frames[k]
        assert np.array_equal(cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB), f.image)
        want = project(f.camera, f.gt, obj.keypoints)
        assert np.allclose(kp[:, :2], want, atol=1e-3)
        inside = (want[:, 0] >= 0) & (want[:, 0] < f.camera.width) & (want[:, 1] >= 0) & (want[:, 1] < f.camera.height)
        assert np.array_equal(kp[:, 2] == 2, inside) and (kp[:, 2] >= 1).all()   # out of view: labelled, not visible


def test_label_from_poses_refuses_a_recording_without_poses(tmp_path):
    from oovpipe.io.mcap_sink import RecordingWriter
    from oovpipe.synth.sequence import synthesize

    src = tmp_path / "with.mcap"
    synthesize(load_object("chair"), src, frames=2, seed=1, width=64, height=48)
    bare = tmp_path / "bare.mcap"
    with RecordingWriter(bare, {"object": "chair"}) as w:
        for k, f in enumerate(McapSource(src)):
            if k == 0:
                w.calibration(f.camera, f.timestamp)
            w.image(f.image, f.timestamp)
    out = tmp_path / "l.json"
    r = runner.invoke(app, ["label", "--from-poses", str(bare), "--out", str(out)])
    assert r.exit_code == 2 and str(bare) in r.output and "record --poses" in r.output, r.output
    assert not out.exists()
    r = runner.invoke(app, ["label", "--from-poses", str(src), "--frames", "one", "--out", str(out)])
    assert r.exit_code == 2 and "--frames" in r.output and not out.exists()
