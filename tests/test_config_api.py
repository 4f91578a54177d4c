"""One way to configure (``oovpipe.config``: defaults < object [tracking] < preset < --set, nested
names dotted), the run's record beside its outputs, and the Python API the CLI is built on."""

import json

import numpy as np
import pytest
from conftest import ROOT, rerun_verify
from typer.testing import CliRunner

import oovpipe
from oovpipe import config
from oovpipe.cli import app
from oovpipe.errors import UserError
from oovpipe.io.mcap_source import McapSource
from oovpipe.objects import load_object
from oovpipe.pose.registry import make_stage

runner = CliRunner()
MODELS = ROOT / "models"


def test_settings_resolve_in_order_defaults_object_preset_set():
    screen = load_object("screen")   # its TOML: [tracking] hand_over = 6
    assert config.resolve(screen).switching.hand_over == 6
    assert config.resolve(load_object("chair")).switching.hand_over == 1 and config.resolve(None).switching.hand_over == 0
    cfg = config.resolve(screen, "s0.5-alone", {"hand_over": "2", "polish.iterations": "5", "pnp.min_confidence": 0.4})
    assert (cfg.in_view_model, cfg.switching.hand_over, cfg.stage.polish.iterations, cfg.stage.pnp.min_confidence) == \
        ("none", 2, 5, 0.4)
    assert config.resolve(screen, "default", {"in_view_model": "s1"}).in_view_model == "s1"   # --set over the preset
    assert config.resolve(screen, "oracle").oracle is True
    opt = config.resolve(screen, "default", {"tracker": "optimise", "iterations": "30", "track_sigmas": "2,1"})
    assert (opt.tracker, opt.stage.iterations, opt.stage.track_sigmas) == ("optimise", 30, (2.0, 1.0))
    assert config.differences(cfg, config.resolve(screen)) == ["in_view_model=none", "hand_over=2", "polish.iterations=5",
                                                              "pnp.min_confidence=0.4"]


@pytest.mark.parametrize("settings, message", [
    ({"bogus": "1"}, "bogus: the particle tracker has no such option"),
    ({"polish.bogus": "1"}, "polish.bogus: the particle tracker has no such option"),
    ({"polish": "1"}, "polish is a group (--set); set one of its fields"),
    ({"polish.iterations": "many"}, "--set polish.iterations=many: not a valid int"),
    ({"tracker": "pnp", "power": "8"}, "power: the pnp tracker has no such option"),
    ({"init": "middle"}, "init 'middle': choose one of pnp, gt"),
])
def test_a_bad_setting_is_named(settings, message):
    import re

    with pytest.raises(UserError, match="^" + re.escape(message)):
        config.resolve(load_object("chair"), "default", settings)


def test_the_filter_uses_its_nested_polish_and_pnp_configs(monkeypatch):
    """``polish.*`` and ``pnp.*`` reach the calls the particle filter makes (not a default config of its own)."""
    from oovpipe.pose import particle_filter
    from oovpipe.pose.steps import polish as polish_step

    seen = {}
    real_refine, real_pnp = polish_step.refine, particle_filter.pose_from_heatmaps

    def refine(heat, camera, obj, pose, cfg, *args):
        seen["polish"] = cfg
        return real_refine(heat, camera, obj, pose, cfg, *args)

    def pnp(heat, camera, obj, cfg, **kw):
        seen["pnp"] = cfg
        return real_pnp(heat, camera, obj, cfg, **kw)

    monkeypatch.setattr(polish_step, "refine", refine)
    monkeypatch.setattr(particle_filter, "pose_from_heatmaps", pnp)
    obj = load_object("chair")
    frames = list(McapSource(ROOT / "recordings" / "chair.mcap", max_frames=3))
    tracker = oovpipe.Tracker(obj, "oracle", {"polish.iterations": 2, "pnp.min_confidence": 0.3, "particles": 100})
    for f in frames:
        tracker(f.image, f.camera, gt=f.gt)
    assert seen["polish"].iterations == 2 and seen["pnp"].min_confidence == 0.3
    assert make_stage("particle", **{"polish.iterations": 4}).cfg.polish.iterations == 4


def test_an_object_toml_with_an_unknown_key_is_refused(tiny_rec, tmp_path):
    chair = (ROOT / "oovpipe" / "objects" / "data" / "chair.toml").read_text()
    for text, named in ((chair.replace("[tracking]", "[tracking]\nhandover = 1"), "unknown key 'handover' in [tracking]"),
                        (chair + "\n[trackin]\nhand_over = 1\n", "unknown section 'trackin'"),
                        (chair.replace("[views]", "[views]\nazimut_deg = [0.0, 1.0]"), "unknown key 'azimut_deg' in [views]")):
        toml = tmp_path / "chair.toml"
        toml.write_text(text)
        r = runner.invoke(app, ["track", str(tiny_rec), "--object", str(toml), "--no-log", "--preset", "oracle"])
        assert r.exit_code == 2 and named in r.output and str(toml) in r.output, r.output
        assert "known: " in r.output and r.output.count("\n") == 1, r.output


def test_an_object_toml_sets_nested_settings_in_its_tracking_tables(tiny_rec, tmp_path):
    """``[tracking.search] accept = 0.9`` is ``--set search.accept=0.9`` for that object, and a
    ``--set`` wins over it; a name no config has is one line naming the object's table."""
    from oovpipe.config import resolve
    from oovpipe.objects import load_object

    chair = (ROOT / "oovpipe" / "objects" / "data" / "chair.toml").read_text()
    toml = tmp_path / "chair.toml"
    toml.write_text(chair + "\n[tracking.search]\naccept = 0.9\n\n[tracking.polish]\niterations = 7\n")
    obj = load_object(str(toml))
    cfg = resolve(obj)
    assert cfg.switching.search.accept == 0.9 and cfg.stage.polish.iterations == 7
    assert resolve(obj, settings={"search.accept": "0.3"}).switching.search.accept == 0.3
    assert resolve(load_object("chair")).switching.search.accept != 0.9
    toml.write_text(chair + "\n[tracking.search]\naccpt = 0.9\n")
    r = runner.invoke(app, ["track", str(tiny_rec), "--object", str(toml), "--no-log", "--preset", "oracle"])
    assert r.exit_code == 2 and "search.accpt" in r.output and "[tracking]" in r.output, r.output
    assert r.output.count("\n") == 1, r.output


def test_a_run_records_its_settings_beside_its_outputs(tiny_rec, tmp_path):
    """``--rrd RUN.rrd`` writes ``RUN.json`` (version, command, object, each network's path and
    sha256, the resolved config, the summary); ``--out-mcap`` carries the same as metadata."""
    import hashlib

    from mcap.reader import make_reader

    rrd, out = tmp_path / "run.rrd", tmp_path / "est.mcap"
    r = runner.invoke(app, ["track", str(tiny_rec), "--models", str(MODELS), "--rrd", str(rrd), "--out-mcap", str(out),
                            "--set", "particles=300", "--set", "polish.iterations=4", "--seed", "3", "--max-frames", "6"])
    assert r.exit_code == 0, r.output
    assert rerun_verify(rrd).returncode == 0
    rec = json.loads(rrd.with_suffix(".json").read_text())
    assert rec["object"] == "chair" and rec["preset"] == "default" and rec["oovpipe"]
    assert rec["config"]["stage"]["particles"] == 300 and rec["config"]["stage"]["seed"] == 3
    assert rec["config"]["stage"]["polish"]["iterations"] == 4 and rec["config"]["switching"]["hand_over"] == 1
    nets = {n["role"]: n for n in rec["networks"]}
    assert set(nets) == {"main", "in_view"} and nets["main"]["s"] == 0.5 and nets["in_view"]["s"] == 1.0
    for n in nets.values():
        assert hashlib.sha256(open(n["path"], "rb").read()).hexdigest() == n["sha256"]
    assert rec["summary"]["all"]["frames"] == 6
    with open(out, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert json.loads(meta["oovpipe.track"]["config"]) == rec["config"]
    assert json.loads(meta["oovpipe.summary"]["summary"])["all"]["frames"] == 6


def test_default_output_names_carry_what_differs(tiny_rec, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = ["track", str(tiny_rec), "--preset", "oracle", "--max-frames", "3", "--no-heatmaps"]
    for extra in ([], ["--set", "particles=200"], ["--set", "polish.iterations=3", "--seed", "2"]):
        r = runner.invoke(app, base + extra)
        assert r.exit_code == 0, r.output
    names = sorted(p.name for p in (tmp_path / "runs").glob("*.rrd"))
    assert names == ["tiny-particle-oracle_s0.5-particles=200.rrd", "tiny-particle-oracle_s0.5-seed=2-polish.iterations=3.rrd",
                     "tiny-particle-oracle_s0.5.rrd"], names
    assert all((tmp_path / "runs" / n).with_suffix(".json").exists() for n in names)
    r = runner.invoke(app, base)
    assert "replacing runs/tiny-particle-oracle_s0.5.rrd" in r.output.replace("\n", "")


def test_the_api_tracks_a_recording_as_track_does(tmp_path):
    """``Tracker(...)(image, camera)`` frame by frame gives the poses of the loop ``track`` runs
    (``Tracker.run`` without overlap), with the shipped networks in a real ONNX Runtime session;
    a ``RerunSink`` writes a file Rerun verifies."""
    frames = list(oovpipe.open(ROOT / "recordings" / "chair.mcap", max_frames=12))
    rrd = tmp_path / "api.rrd"
    with oovpipe.Tracker("chair", models=MODELS, sinks=[oovpipe.RerunSink(rrd)], particles=300) as tracker:
        ests = [tracker(f.image, f.camera, f.timestamp) for f in frames]
    assert rerun_verify(rrd).returncode == 0 and not rrd.with_name("api.rrd.part").exists()
    loop = oovpipe.Tracker("chair", models=MODELS, particles=300).run(frames, overlap=False)
    assert [e.pose is not None for e in ests] == [r.pose is not None for r in loop]
    for e, r in zip(ests, loop):
        assert np.allclose(e.pose.t, r.pose.t) and np.allclose(e.pose.R, r.pose.R)
    errors = [oovpipe.pose_error(e.pose, f.gt, f.camera, tracker.object.keypoints) for e, f in zip(ests, frames)]
    assert sum(e.rot_deg < 5 and e.trans_pct < 5 for e in errors) >= 11, errors
    assert ests[0].reinit and not any(e.lost for e in ests)


def test_the_api_undistorts_a_distorted_camera_and_takes_gray_images():
    """A camera with distortion coefficients: the stage sees the undistorted frame and a pinhole camera."""
    frames = list(oovpipe.open(ROOT / "recordings" / "chair.mcap", max_frames=2))
    seen = []

    class Spy:
        name = "spy"

        def __call__(self, frame, heat, est):
            seen.append(frame)

    from dataclasses import replace

    distorted = replace(frames[0].camera, distortion=np.array([-0.2, 0.05, 0.0, 0.0, 0.0]))
    tracker = oovpipe.Tracker("chair", "oracle", sinks=[Spy()], particles=100)
    tracker(frames[0].image, distorted, gt=frames[0].gt)
    tracker(frames[1].image[:, :, 0], frames[1].camera, gt=frames[1].gt)
    assert seen[0].camera.distortion is None and not np.array_equal(seen[0].image, frames[0].image)
    assert seen[1].image.shape == frames[1].image.shape and np.array_equal(seen[1].image[:, :, 2], frames[1].image[:, :, 0])
    with pytest.raises(ValueError, match="uint8"):
        tracker(frames[0].image.astype(np.float32), frames[0].camera)


def test_open_refuses_a_video_without_its_calibration(tmp_path):
    with pytest.raises(UserError, match="calib"):
        oovpipe.open(tmp_path / "clip.mp4")
