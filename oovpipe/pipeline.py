"""``oovpipe track`` assembled from its parts: source, heatmapper, pose stage, sinks.
The CLI fills ``TrackOptions``; everything else happens here."""

from __future__ import annotations

import contextlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

from oovpipe.errors import UserError, signal_name
from oovpipe.io.undistort import undistort_frames
from oovpipe.models import MODELS_DIR, oracle_name, resolve_model, scale_in_name
from oovpipe.objects import load_object
from oovpipe.pose.registry import TRACKERS
from oovpipe.track import run_track, summarise


@dataclass(frozen=True)
class TrackOptions:
    rec: Path | None = None
    model: str = "s0.5"
    tracker: str = "particle"
    rrd: Path | None = None
    out_mcap: Path | None = None
    particles: int = 1000
    weighting: str = "sum"
    refine: bool | None = None
    corners: bool | None = None
    log_heatmaps: bool = True
    log: bool = True
    init: str = "pnp"
    oracle: bool = False
    spawn: bool = False
    connect: bool = False
    camera: int | None = None
    video: Path | None = None
    calib: Path | None = None
    object: str | None = None
    record: Path | None = None
    image_topic: str | None = None
    max_frames: int | None = None
    threads: int = 2
    seed: int = 0
    crop: str = "object"
    in_view_model: str = "auto"   # a model name, "none", or "auto" (see ``in_view_model_name``)
    in_view_points: int | None = None   # None: the object's (``ObjectModel.in_view_points``)
    close_up_weight: float = 2.0  # particle: the in-view model's share in the close-ups (``run_track``'s support_weight)


def make_stage(name: str, particles: int = 1000, seed: int = 0, weighting: str = "sum", refine: bool | None = None,
               corners: bool | None = None):
    if name not in TRACKERS:
        raise UserError(f"unknown tracker {name!r}; choose one of {', '.join(TRACKERS)}")
    if name == "particle":
        from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter

        return ParticleFilter(ParticleConfig(particles=particles, seed=seed, weighting=weighting, refine=refine,
                                             corners=corners))
    return TRACKERS[name]()


def _source(o: TrackOptions):
    """(frames, object name or None, label, total or None). A recording's frames come
    undistorted; live frames raw (so that --record keeps them so), ``run_track_command``
    undistorts them after the recording tap."""
    from oovpipe.io.calibration import load_calibration

    cam = load_calibration(o.calib) if o.calib else None
    if o.rec is not None:
        from oovpipe.io.mcap_source import McapSource

        src = McapSource(o.rec, image_topic=o.image_topic, camera=cam, max_frames=o.max_frames)
        return src, src.object_name, o.rec.stem, len(src)
    if cam is None:
        raise UserError("live input needs --calib CAL.yaml (OpenCV or ROS camera_info YAML)")
    from oovpipe.io.capture import video_frames

    if o.record is not None:
        from oovpipe.io.mcap_sink import check_recordable

        check_recordable(cam, str(o.calib))
    source = o.camera if o.camera is not None else str(o.video)
    label = f"camera{o.camera}" if o.camera is not None else Path(o.video).stem
    return video_frames(source, cam, o.max_frames, undistort=False), None, label, o.max_frames


def _print_summary(con: Console, s: dict, label: str) -> None:
    t = Table(title=f"track {label}")
    for c in ("visible", "frames", "rot med/p95 deg", "trans med/p95 %", "reproj med/p95 px", "tracked"):
        t.add_column(c, justify="right")

    def row(name, r):
        if "rot_median_deg" not in r:
            return [name, str(r["frames"]), "-", "-", "-", "-"]
        return [name, str(r["frames"]), f"{r['rot_median_deg']:.2f} / {r['rot_p95_deg']:.2f}",
                f"{r['trans_median_pct']:.2f} / {r['trans_p95_pct']:.2f}",
                f"{r['reproj_median_px']:.1f} / {r['reproj_p95_px']:.1f}",
                f"{100 * r['tracked']:.1f}%" if "tracked" in r else "-"]

    t.add_row(*row("all", s["all"]))
    for b in s["bins"]:
        t.add_row(*row(b["visible"], b))
    con.print(t)
    fps = s["fps"]
    parts = [f"{k} {v:.1f}" for k, v in fps.items() if v]
    ms = s["ms_per_frame"]
    con.print("fps: " + ", ".join(parts) + "  (ms/frame: " + ", ".join(f"{k} {v:.2f}" for k, v in ms.items()) + ")")
    con.print(f"re-initialisations: {s['reinits']}, lost-track events: {s['lost']}")
    if s.get("in_view_model_frames"):
        con.print(f"in-view model on {s['in_view_model_frames']} of {s['all']['frames']} frames"
                  + (f", beside --model's on {s['support_frames']}" if s.get("support_frames") else ""))


def run_track_command(o: TrackOptions, progress_factory) -> dict:
    frames, rec_object, label, total = _source(o)
    obj = load_object(o.object or rec_object or _no_object(o))
    heatmapper, model_label = _heatmapper(o, o.model, obj, 0.5)
    in_view = None
    in_view_name = in_view_model_name(o, obj.name)
    if in_view_name is not None:
        in_view, in_view_label = _heatmapper(o, in_view_name, obj, 1.0)
        model_label += "+" + in_view_label
    stage = make_stage(o.tracker, o.particles, o.seed, o.weighting, o.refine, o.corners)
    con = Console()
    logger, stream, rrd_path = None, None, None
    done: list = []              # the frames tracked, also when a signal stops the loop
    stopped: KeyboardInterrupt | None = None
    if o.log:
        from oovpipe.io.rerun_log import RerunLogger, open_recording

        if o.spawn or o.connect:
            stream = open_recording("spawn" if o.spawn else "connect")
        else:
            rrd_path = o.rrd or Path("runs") / f"{label}-{o.tracker}-{model_label}.rrd"
            rrd_path.parent.mkdir(parents=True, exist_ok=True)
            stream = open_recording("save", str(rrd_path) + ".part")
    try:
        if stream is not None:
            logger = RerunLogger(stream, obj, log_heatmaps=o.log_heatmaps)
        stopped = _track_frames(o, frames, heatmapper, stage, obj, in_view, logger, label, model_label, total,
                                progress_factory, done)
    except KeyboardInterrupt as e:   # before the first frame or after the loop: the files are finished all the same
        stopped = e
    finally:
        if stream is not None:
            stream.flush()
            stream.disconnect()
            if rrd_path is not None:
                os.replace(str(rrd_path) + ".part", rrd_path)
    if not done:
        if stopped is not None:
            raise stopped
        raise UserError(f"{o.rec or 'input'}: no frames were tracked")
    summary = summarise(done)
    summary.update({"input": str(o.rec or label), "model": model_label, "tracker": o.tracker,
                    "object": obj.name, "rrd": str(rrd_path) if rrd_path else None})
    _print_summary(con, summary, f"{label} ({o.tracker}, {model_label})")
    if stopped is not None:
        summary["interrupted"] = signal_name(stopped)
        con.print(f"stopped by {summary['interrupted']} after {len(done)}" + (f" of {total}" if total else "")
                  + " frames; the files hold the frames tracked")
    if rrd_path:
        con.print(f"wrote {rrd_path}; open it with: [bold]rerun {rrd_path}[/bold]")
    return summary


def _track_frames(o: TrackOptions, frames, heatmapper, stage, obj, in_view, logger, label, model_label, total,
                  progress_factory, done: list) -> KeyboardInterrupt | None:
    """The tracking loop with its MCAP sink and progress bar; each frame's result lands in ``done``.
    Returns the signal that stopped it (the MCAP file finished all the same), or None."""
    stopped = None
    with contextlib.ExitStack() as stack:
        writer = None
        out = o.record or o.out_mcap
        if out is not None:
            from oovpipe.io.mcap_sink import RecordingWriter

            writer = stack.enter_context(RecordingWriter(out, {"object": obj.name, "generator": "oovpipe track",
                                                               "model": model_label, "tracker": o.tracker}))
        if o.record is not None:
            frames = _recording(frames, writer)
        frames = undistort_frames(frames)   # once, in the source: every stage sees a pinhole camera
        bar = stack.enter_context(progress_factory())
        task = bar.add_task(f"track {label}", total=total, info="")

        def on_frame(r):
            done.append(r)
            info = f"rot {r.error.rot_deg:.1f} deg" if r.error else ""
            bar.update(task, advance=1, info=info)

        try:
            run_track(frames, heatmapper, stage, obj, init=o.init, logger=logger, writer=writer,
                      on_frame=on_frame, crop=o.crop, in_view=in_view,
                      in_view_points=o.in_view_points or obj.in_view_points, support_weight=o.close_up_weight)
        except KeyboardInterrupt as e:
            stopped = e
    return stopped


def in_view_model_name(o: TrackOptions, object_name: str, models_dir: Path = MODELS_DIR) -> str | None:
    """The second network's name, or None. ``auto`` (the default) takes the object's shipped s1
    model while ``--model`` names a shipped ReNet model with s < 1 (``s0.5``, ``s0.25``): on the
    shipped recordings that (with s1's support in the close-ups, ``--close-up-weight``) tracks the
    chair 94-95% of the frames instead of 51-52%, the screen 97-100% instead of 81-86%, the
    keyboard 83-89% instead of 67-75%. Not with a model file, an hourglass, s1 itself or
    --oracle, whose heatmaps stay those of the one s it names."""
    if o.in_view_model != "auto":
        return None if o.in_view_model == "none" else o.in_view_model
    if o.oracle or not re.fullmatch(r"s\d+(\.\d+)?", o.model) or scale_in_name(o.model) >= 1:
        return None
    return "s1" if (models_dir / f"{object_name}_s1.onnx").exists() else None


def _heatmapper(o: TrackOptions, model: str, obj, default_s: float):
    """The network that ``model`` names (or, with --oracle, perfect heatmaps at the s it names) and its label."""
    if o.oracle:
        from oovpipe.heatmaps.oracle import OracleHeatmapper

        heatmapper = OracleHeatmapper(obj, s=scale_in_name(model) or default_s)
        return heatmapper, oracle_name(heatmapper.s)
    from oovpipe.heatmaps.onnx import OnnxHeatmapper

    path = resolve_model(model, obj.name)
    heatmapper = OnnxHeatmapper(path, threads=o.threads)
    heatmapper.check_object(obj, str(o.rec or "the input"))
    return heatmapper, path.stem.removeprefix(obj.name + "_")


def _recording(frames, writer):
    """Pass frames through, writing each image (and the calibration once) to ``writer``."""
    first = True
    for f in frames:
        if first:
            writer.calibration(f.camera, f.timestamp)
            first = False
        writer.image(f.image, f.timestamp)
        yield f


def _no_object(o: TrackOptions) -> str:
    raise UserError(f"{o.rec or 'the input'}: the object is not recorded; pass --object chair|screen|keyboard|FILE.toml")
