"""The commands as a user runs them (typer's CliRunner), with real files."""

import json
import subprocess
import sys

import pytest
from conftest import oovpipe, rerun_run, rerun_verify, rrd_rows
from typer.testing import CliRunner

from oovpipe.cli import app

runner = CliRunner()
COMMANDS = ["synth", "record", "inspect", "replay", "train", "export", "track", "evaluate-heatmaps", "compare"]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_help_has_examples(cmd):
    r = runner.invoke(app, [cmd, "--help"])
    assert r.exit_code == 0, r.output
    assert "Example" in r.output


def test_help_keeps_every_bracketed_word():
    """An option's help that names a TOML table ([tracking]) or an extra (oovpipe[ray]) shows it:
    rich markup would take an unescaped [word] for a style and drop it."""
    import re

    import typer

    group = typer.main.get_command(app)
    for name, cmd in group.commands.items():
        words = {w for p in cmd.params for w in re.findall(r"\\?\[[a-z_]+\]", p.help or "")}
        if not words:
            continue
        out = " ".join(runner.invoke(app, [name, "--help"], env={"COLUMNS": "400"}).output.split())
        for w in words:
            assert w.lstrip("\\") in out, f"oovpipe {name} --help lost {w}"


def test_synth_inspect_replay(tmp_path):
    rec = tmp_path / "s.mcap"
    r = runner.invoke(app, ["synth", "screen", "--out", str(rec), "--frames", "6", "--width", "160", "--height", "120"])
    assert r.exit_code == 0, r.output
    assert "6 frames" in r.output
    r = runner.invoke(app, ["synth", "screen", "--out", str(rec), "--frames", "6"])
    assert r.exit_code != 0 and "--overwrite" in r.output
    r = runner.invoke(app, ["inspect", str(rec)])
    assert r.exit_code == 0 and "/camera/image" in r.output and "object: screen" in r.output
    rrd = tmp_path / "replay.rrd"
    r = runner.invoke(app, ["replay", str(rec), "--rrd", str(rrd)])
    assert r.exit_code == 0, r.output
    v = rerun_verify(rrd)
    assert v.returncode == 0, v.stderr
    rows = rrd_rows(rrd)   # every frame's image and true camera, the camera model and the object once
    assert rows["/world/camera/image:EncodedImage"] == 6 and rows["/world/gt_camera:Transform3D"] == 6
    assert rows["/world/camera/image:Pinhole"] == 1 and rows["/world/object:Mesh3D"] == 1
    assert rows["/world/camera/image/gt:LineStrips2D"] == 6 and "/world/camera:Transform3D" not in rows


def test_track_oracle_writes_verified_rrd_and_estimates(tiny_rec, tmp_path):
    rrd, est = tmp_path / "t.rrd", tmp_path / "est.mcap"
    r = runner.invoke(app, ["track", str(tiny_rec), "--oracle", "--rrd", str(rrd), "--out-mcap", str(est),
                            "--particles", "300"])
    assert r.exit_code == 0, r.output
    assert "tracked" in r.output and "rerun " + str(rrd) in r.output.replace("\n", "")
    assert rerun_verify(rrd).returncode == 0
    rows = rrd_rows(rrd)   # each frame: image, estimated and true camera, drawings, heatmaps, particles, errors
    for entity in ("/world/camera/image:EncodedImage", "/world/camera:Transform3D", "/world/gt_camera:Transform3D",
                   "/world/camera/image/estimate:LineStrips2D", "/world/camera/image/gt:LineStrips2D",
                   "/world/camera/image/keypoints:Points2D", "/heatmaps/canvas:EncodedImage", "/world/particles:Points3D",
                   "/metrics/error/rotation_deg:Scalars", "/metrics/run/visible_fraction:Scalars"):
        assert rows.get(entity) == 12, (entity, rows.get(entity))
    assert rows["/world/camera/image:Pinhole"] == 1 and rows["/world/object:Mesh3D"] == 1
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from oovpipe.geometry import Pose, pose_error
    from oovpipe.io.mcap_source import McapSource
    from oovpipe.objects import load_object

    with open(est, "rb") as f:
        msgs = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(msgs) == 12 and {m.channel.topic for m in msgs} == {"/oovpipe/estimate"}
    assert msgs[0].schema.name == "foxglove.PoseInFrame"
    # the estimates against the ground truth of the same frames: the oracle's heatmaps track it closely
    truth = {f.timestamp: f for f in McapSource(tiny_rec)}
    keypoints = load_object("chair").keypoints
    for m in msgs:
        p, q = m.decoded_message.pose.position, m.decoded_message.pose.orientation
        frame = truth[m.message.log_time]
        e = pose_error(Pose.from_quat([q.x, q.y, q.z, q.w], [p.x, p.y, p.z]), frame.gt, frame.camera, keypoints)
        assert e.rot_deg < 3 and e.trans_pct < 3, (frame.index, e)


@pytest.mark.parametrize("model,s", [("s0.5", 0.5), ("s0.25", 0.25), ("hourglass_s1", 1.0)])
def test_track_oracle_at_the_scale_the_model_names(tiny_rec, tmp_path, model, s):
    j = tmp_path / "s.json"
    r = runner.invoke(app, ["track", str(tiny_rec), "--oracle", "--model", model, "--no-log", "--particles", "200",
                            "--summary-json", str(j)])
    assert r.exit_code == 0, r.output
    res = json.loads(j.read_text())
    assert res["model"] == f"oracle_s{s:g}"
    assert s == 1.0 or res["all"]["tracked"] > 0.9


def test_track_with_an_in_view_model(tiny_rec, tmp_path):
    j = tmp_path / "s.json"
    r = runner.invoke(app, ["track", str(tiny_rec), "--oracle", "--in-view-model", "s1", "--no-log", "--particles", "300",
                            "--summary-json", str(j)])
    assert r.exit_code == 0, r.output
    res = json.loads(j.read_text())
    assert res["model"] == "oracle_s0.5+oracle_s1"
    assert 0 < res["in_view_model_frames"] < 12 and "in-view model on" in r.output
    assert 0 < res["ms_first_frame"] < res["ms_per_frame"]["frame"] * res["all"]["frames"]   # one frame's of them all
    # the frames with fewer than --in-view-points in view run both (the tiny approach has 6-10 in view)
    rrd = tmp_path / "t.rrd"
    for weight, support in (("2", True), ("0", False)):
        r = runner.invoke(app, ["track", str(tiny_rec), "--oracle", "--in-view-model", "s1", "--rrd", str(rrd),
                                "--particles", "300", "--in-view-points", "9", "--close-up-weight", weight,
                                "--summary-json", str(j)])
        assert r.exit_code == 0, r.output
        res = json.loads(j.read_text())
        assert (0 < res["support_frames"] <= 11 - res["in_view_model_frames"]) == support
        assert ("beside the main model on" in r.output) == support
    printed = rerun_run("rrd", "print", str(rrd))                   # the Rerun file says which networks ran
    assert printed.returncode == 0 and "/metrics/run/networks" in printed.stdout + printed.stderr
    assert "/metrics/run/heatmap_s" in printed.stdout + printed.stderr


def test_track_takes_the_objects_in_view_points(tiny_rec, tmp_path):
    """Without --in-view-points, the object's [tracking] in_view_points decides where s1 runs
    alone: at 9 (of the chair's 10) the tiny approach's later frames run both networks."""
    from importlib import resources

    chair = resources.files("oovpipe.objects").joinpath("data/chair.toml").read_text()
    assert "[tracking]\n" in chair
    j = tmp_path / "s.json"
    counts = {}
    for points in (None, 9):
        toml = tmp_path / f"chair-{points}.toml"
        toml.write_text(chair.replace("[tracking]\n", f"[tracking]\nin_view_points = {points}\n", 1) if points else chair)
        r = runner.invoke(app, ["track", str(tiny_rec), "--object", str(toml), "--oracle", "--in-view-model", "s1",
                                "--no-log", "--particles", "300", "--summary-json", str(j)])
        assert r.exit_code == 0, r.output
        counts[points] = json.loads(j.read_text())
    assert counts[9]["support_frames"] > 0 and counts[9]["in_view_model_frames"] < counts[None]["in_view_model_frames"]


def test_track_with_onnx_model(tiny_rec, tiny_model, tmp_path):
    rrd = tmp_path / "m.rrd"
    r = runner.invoke(app, ["track", str(tiny_rec), "--model", str(tiny_model), "--tracker", "pnp", "--rrd", str(rrd)])
    assert r.exit_code == 0, r.output
    assert rerun_verify(rrd).returncode == 0
    rows = rrd_rows(rrd)
    assert rows["/world/camera/image:EncodedImage"] == 12 and rows["/heatmaps/canvas:EncodedImage"] == 12
    assert rows["/metrics/run/heatmap_s:Scalars"] == 12


@pytest.mark.parametrize("args,message", [
    (["track", "nope.mcap"], "no such file"),
    (["track", "{rec}", "--model", "s0.77"], "not found"),
    (["track", "{rec}", "--in-view-model", "s0.77"], "not found"),
    (["track", "{rec}", "--object", "screen", "--model", "{model}"], "pick a screen model"),
    (["inspect", "{bad}"], "not an MCAP file"),
    (["track", "{rec}", "--calib", "{badcal}", "--oracle"], "calibration"),
    (["train", "chair", "--close-distance", "0.8", "0.3"], "0 < NEAR <= FAR"),
])
def test_bad_input_is_one_clear_line(args, message, tiny_rec, tiny_model, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_text("hello")
    badcal = tmp_path / "cal.yaml"
    badcal.write_text("image_width: [\n")
    args = [a.format(rec=tiny_rec, model=tiny_model, bad=bad, badcal=badcal) for a in args]
    r = runner.invoke(app, args)
    assert r.exit_code == 2
    assert message in r.output
    assert "Traceback" not in r.output
    assert len([ln for ln in r.output.splitlines() if ln.strip()]) <= 3


def test_export_through_the_cli(tiny_checkpoint, tmp_path):
    """``oovpipe export`` writes an ONNX file whose metadata says what the network is (a garbage
    .pt: tests/test_bad_input.py::test_export_of_what_is_not_a_checkpoint)."""
    pytest.importorskip("torch")
    import onnxruntime as ort

    out = tmp_path / "sub" / "chair_s0.5.onnx"
    r = oovpipe("export", tiny_checkpoint, out, "--recipe", "train-tiny")
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"wrote {out}" in r.stdout and "object chair, s 0.5, N 64, arch renet, steps 2 in all" in r.stdout.replace("\n", " ")
    meta = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).get_modelmeta().custom_metadata_map
    from oovpipe.objects import load_object

    assert json.loads(meta["keypoint_names"]) == list(load_object("chair").keypoint_names)
    assert {k: meta[k] for k in ("object", "s", "N", "M", "arch", "config", "data", "steps")} == {
        "object": "chair", "s": "0.5", "N": "64", "M": "64", "arch": "renet", "config": "tiny", "data": "synth",
        "steps": "2"}
    assert "val_in_pck05" in json.loads(meta["validation"])
    prov = json.loads(meta["provenance"])
    assert (prov["total_steps"], prov["recipe"], prov["init_from"]) == (2, "train-tiny", None) and meta["total_steps"] == "2"
    assert prov["history"][0]["out"] == tiny_checkpoint.name and prov["wall_s"] >= 0
    assert not list(out.parent.glob("*.part*"))


def test_console_script_tracks_and_has_no_traceback(tmp_path, tiny_rec):
    """The installed ``oovpipe`` entry point end to end in a process of its own (the other tests
    here invoke the app in-process): a track that writes its summary, and a bad file's one line."""
    exe = str(__import__("pathlib").Path(sys.executable).parent / "oovpipe")
    j = tmp_path / "s.json"
    r = subprocess.run([exe, "track", str(tiny_rec), "--oracle", "--no-log", "--particles", "200", "--summary-json", str(j)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads(j.read_text())
    assert summary["all"]["frames"] == 12 and summary["all"]["tracked"] > 0.9, summary["all"]
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 20)
    r = subprocess.run([exe, "inspect", str(bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "not an MCAP file" in r.stderr


def test_record_from_video_and_live_track(tmp_path, tiny_rec, tiny_model):
    """A video file stands in for the camera: record it, and track it live with --record."""
    import cv2

    from oovpipe.io.calibration import save_calibration
    from oovpipe.io.mcap_source import McapSource

    src = McapSource(tiny_rec)
    video = tmp_path / "v.avi"
    vw = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    for f in src:
        vw.write(cv2.cvtColor(f.image, cv2.COLOR_RGB2BGR))
    vw.release()
    cal = tmp_path / "cal.yaml"
    save_calibration(src.camera, cal)
    out = tmp_path / "rec.mcap"
    r = runner.invoke(app, ["record", "--video", str(video), "--calib", str(cal), "--out", str(out), "--object", "chair"])
    assert r.exit_code == 0, r.output
    assert len(list(McapSource(out))) == 12 and McapSource(out).object_name == "chair"
    live = tmp_path / "live.mcap"
    r = runner.invoke(app, ["track", "--video", str(video), "--calib", str(cal), "--object", "chair", "--model",
                            str(tiny_model), "--tracker", "pnp", "--record", str(live), "--no-log"])
    assert r.exit_code == 0, r.output
    rec = McapSource(live)
    assert rec.object_name == "chair" and len(list(rec)) == 12
    assert {t.topic for t in rec.topics} >= {"/camera/image", "/camera/calibration"}
    # no ground truth in a live feed: the oracle cannot run, and says so in one line
    r = runner.invoke(app, ["track", "--video", str(video), "--calib", str(cal), "--object", "chair", "--oracle",
                            "--no-log"])
    assert r.exit_code == 2 and "ground-truth" in r.output


def test_record_from_image_folder(tmp_path):
    import cv2
    import numpy as np

    from oovpipe.geometry import Camera
    from oovpipe.io.calibration import save_calibration
    from oovpipe.io.mcap_source import McapSource

    d = tmp_path / "imgs"
    d.mkdir()
    for i in range(3):
        cv2.imwrite(str(d / f"{i:03d}.png"), np.full((48, 64, 3), 40 * i, np.uint8))
    cal = tmp_path / "cal.yaml"
    save_calibration(Camera.from_fov(64, 48), cal)
    out = tmp_path / "f.mcap"
    r = runner.invoke(app, ["record", "--images", str(d), "--calib", str(cal), "--out", str(out)])
    assert r.exit_code == 0, r.output
    frames = list(McapSource(out))
    assert [int(f.image[0, 0, 0]) for f in frames] == [0, 40, 80]
    wrong = tmp_path / "wrong.yaml"
    save_calibration(Camera.from_fov(640, 480), wrong)
    r = runner.invoke(app, ["record", "--images", str(d), "--calib", str(wrong), "--out", str(tmp_path / "w.mcap")])
    assert r.exit_code == 2 and "calibration is 640x480" in r.output
    assert not (tmp_path / "w.mcap").exists()


def test_track_sets_stage_config_fields_by_name(tiny_rec, tmp_path):
    """--set FIELD=VALUE reaches every pose stage's config (not only the particle filter's); a bad
    field or value is one line naming it, exit 2."""
    j = tmp_path / "s.json"
    r = runner.invoke(app, ["track", str(tiny_rec), "--preset", "oracle", "--no-log", "--tracker", "optimise",
                            "--set", "iterations=3", "--set", "track_sigmas=2,1", "--summary-json", str(j)])
    assert r.exit_code == 0, r.output
    assert json.loads(j.read_text())["model"] == "oracle_s0.5" and json.loads(j.read_text())["tracker"] == "optimise"
    for args, message in ((["--tracker", "optimise", "--set", "iterations=many"], "--set iterations=many: not a valid int"),
                          (["--tracker", "pnp", "--set", "power=8"], "power: the pnp tracker has no such option"),
                          (["--tracker", "pnp", "--particles", "10"], "particles: the pnp tracker has no such option"),
                          (["--set", "weighting=max"], "weighting 'max'; choose one of sum, loglik"),
                          (["--set", "power"], "give FIELD=VALUE"),
                          (["--preset", "fast"], "unknown preset 'fast'")):
        r = runner.invoke(app, ["track", str(tiny_rec), "--preset", "oracle", "--no-log", *args])
        assert r.exit_code == 2 and message in r.output and "Traceback" not in r.output, (args, r.output)
