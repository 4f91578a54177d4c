"""``oovpipe track``: the options, grouped by part (source, heatmapper, pose stage, sinks), and the
assembly of those parts around ``tracking.run_track``."""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from oovpipe.commands.common import ModelDirs, Tracker, progress
from oovpipe.errors import UserError, exit_code, signal_name
from oovpipe.heatmaps.switching import CROPS, PRESETS, HeatmapperChoice, SwitchingConfig


@dataclass(frozen=True)
class SourceOptions:
    """A recording, or a live camera / video file with its calibration (and a tap to record it)."""

    rec: Path | None = None
    camera: int | None = None
    video: Path | None = None
    calib: Path | None = None
    object: str | None = None
    record: Path | None = None
    image_topic: str | None = None
    max_frames: int | None = None


@dataclass(frozen=True)
class SwitchingOptions:
    """``SwitchingConfig`` with the object's own ``in_view_points`` and ``hand_over`` where None."""

    crop: str = "object"
    in_view_points: int | None = None
    close_up_weight: float = 2.0
    hand_over: int | None = None

    def config(self, obj) -> SwitchingConfig:
        return SwitchingConfig(self.crop, self.in_view_points or obj.in_view_points, self.close_up_weight,
                               obj.hand_over if self.hand_over is None else self.hand_over)


@dataclass(frozen=True)
class StageOptions:
    """The pose stage by name, its config fields to set (``registry.stage_config``), the start."""

    tracker: str = "particle"
    settings: dict = field(default_factory=dict)
    init: str = "pnp"
    overlap: bool = True      # the next frame's networks (and the logging) in threads beside the stage


@dataclass(frozen=True)
class SinkOptions:
    """Rerun (a file, a spawned or a running viewer, or none) and an MCAP of the estimates."""

    rrd: Path | None = None
    log: bool = True
    log_heatmaps: bool = True
    spawn: bool = False
    connect: bool = False
    out_mcap: Path | None = None


@dataclass(frozen=True)
class TrackOptions:
    source: SourceOptions = SourceOptions()
    networks: HeatmapperChoice = HeatmapperChoice()
    switching: SwitchingOptions = SwitchingOptions()
    stage: StageOptions = StageOptions()
    sinks: SinkOptions = SinkOptions()


def track(
    rec: Annotated[Path | None, typer.Argument(help="MCAP recording (or use --camera / --video).")] = None,
    preset: Annotated[str, typer.Option(help=f"Networks: {' | '.join(PRESETS)} (default: s0.5, with the object's s1 "
                                             "while enough keypoints are in view and beside it in the close-ups; "
                                             "s0.5-alone: s0.5 only; oracle: perfect heatmaps at s0.5).")] = "default",
    model: Annotated[str | None, typer.Option(help="Replace the preset's main model: a name like s0.5 or hourglass_s0.5 "
                                                   "(<object>_<name>.onnx in --models, OOVPIPE_MODELS or the "
                                                   "shipped models) or a path.")] = None,
    in_view_model: Annotated[str | None, typer.Option(
        help="Replace the preset's in-view model (s1 by default): a name, a path or none.")] = None,
    oracle: Annotated[bool | None, typer.Option(help="Ground-truth Gaussians, not networks (upper bound), at the s the "
                                                     "models name.", show_default=False)] = None,
    tracker: Annotated[Tracker, typer.Option(help="Pose stage.")] = Tracker.particle,
    set_: Annotated[list[str] | None, typer.Option("--set", help="A pose-stage config field, FIELD=VALUE (repeatable), "
                                                                 "e.g. --set power=8, --set iterations=30 (optimise).")] = None,
    rrd: Annotated[Path | None, typer.Option(help="Rerun file [default: runs/<rec>-<tracker>-<model>.rrd].")] = None,
    out_mcap: Annotated[Path | None, typer.Option(help="Also write the estimates (/oovpipe/estimate) to this MCAP.")] = None,
    particles: Annotated[int | None, typer.Option(min=1, help="Particle count (particle tracker) [default: 1000].")] = None,
    weighting: Annotated[str | None, typer.Option(help="Particle weights: sum (the paper's sum of heatmap values) or loglik.")] = None,
    refine: Annotated[bool | None, typer.Option(
        help="Particle filter: polish each estimate by Newton steps on the heatmaps (default: when the keypoints span 3D, and for a planar "
             "target while part of it is out of the frame on s < 1 maps alone).",
        show_default=False)] = None,
    corners: Annotated[bool | None, typer.Option(
        help="Particle filter: polish each estimate on a chessboard target's corners in the frame (default: for an "
             "object with a [target]).", show_default=False)] = None,
    heatmaps: Annotated[bool, typer.Option(help="Log heatmaps to Rerun (--no-heatmaps: faster, smaller).")] = True,
    log: Annotated[bool, typer.Option(help="Log to Rerun at all (--no-log for timing).")] = True,
    init: Annotated[str, typer.Option(help="Initial pose: pnp (from the first frame's heatmaps) or gt.")] = "pnp",
    spawn: Annotated[bool, typer.Option(help="Stream to a new Rerun viewer instead of a file.")] = False,
    connect: Annotated[bool, typer.Option(help="Stream to a running Rerun viewer.")] = False,
    camera: Annotated[int | None, typer.Option(help="Live camera index instead of a recording.")] = None,
    video: Annotated[Path | None, typer.Option(help="A video file instead of a recording.")] = None,
    calib: Annotated[Path | None, typer.Option(help="Calibration YAML (live input, or to override the recording's).")] = None,
    object: Annotated[str | None, typer.Option(help="Object, when the input does not name one.")] = None,
    record_to: Annotated[Path | None, typer.Option("--record", help="Live input: record frames and estimates to this MCAP.")] = None,
    image_topic: Annotated[str | None, typer.Option(help="Image topic (default: by schema).")] = None,
    max_frames: Annotated[int | None, typer.Option(help="Stop after this many frames.")] = None,
    threads: Annotated[int | None, typer.Option(min=1, help="ONNX Runtime threads per network [default: 1 with "
                                                             "--overlap and logging, where the pose stage and the "
                                                             "logger need the other core; 2 otherwise].")] = None,
    seed: Annotated[int | None, typer.Option(help="Particle filter seed [default: 0].")] = None,
    crop: Annotated[str, typer.Option(
        help="Network input: object (a square around the object under the previous pose) or centre (the fixed centre square).")] = "object",
    in_view_points: Annotated[int | None, typer.Option(
        min=1, help="Keypoints in the frame that switch to the in-view model alone (default: the object's, "
                    "[tracking] in_view_points in its TOML; 4, the keyboard 6).")] = None,
    close_up_weight: Annotated[float, typer.Option(
        min=0.0, help="Particle tracker, close-ups (fewer than --in-view-points keypoints in the frame): both models "
                      "run, and the in-view model's heatmap values count this many times beside the main one's in the "
                      "particle weights; 0: the main model alone there.")] = 2.0,
    hand_over: Annotated[int | None, typer.Option(
        min=0, help="From --in-view-points keypoints in the frame, for this many counts more the main model's heatmaps "
                    "still weigh beside the in-view model's (default: the object's, [tracking] hand_over in its "
                    "TOML, or 0).")] = None,
    overlap: Annotated[bool, typer.Option(help="Read the next frame and run its networks, and log to Rerun, in threads "
                                               "beside the pose stage (the next frame's square then comes from the pose "
                                               "one frame older); --no-overlap: one thing at a time.")] = True,
    summary_json: Annotated[Path | None, typer.Option(help="Write the summary as JSON here.")] = None,
    models: ModelDirs = None,
) -> None:
    """Track the camera pose through a recording (or a live camera) and log every step to Rerun.

    Examples: [bold]oovpipe track recordings/chair.mcap[/bold];
    [bold]oovpipe track recordings/chair.mcap --preset s0.5-alone[/bold];
    [bold]oovpipe track recordings/chair.mcap --model s1 --tracker optimise --set iterations=30[/bold];
    [bold]oovpipe track --camera 0 --calib cam.yaml --object chair --record runs/live.mcap[/bold]
    """
    from oovpipe.pose.registry import parse_settings

    if init not in ("pnp", "gt"):
        raise typer.BadParameter("--init must be pnp or gt")
    if crop not in CROPS:
        raise typer.BadParameter(f"--crop must be one of {', '.join(CROPS)}")
    if rec is None and camera is None and video is None:
        raise typer.BadParameter("give a recording, --camera or --video")
    settings = {k: v for k, v in (("particles", particles), ("weighting", weighting), ("refine", refine),
                                  ("corners", corners), ("seed", seed)) if v is not None}
    settings.update(parse_settings(set_ or []))
    opts = TrackOptions(
        SourceOptions(rec, camera, video, calib, object, record_to, image_topic, max_frames),
        HeatmapperChoice(preset, model, in_view_model, oracle, threads or (1 if overlap and log else 2), tuple(models or ())),
        SwitchingOptions(crop, in_view_points, close_up_weight, hand_over),
        StageOptions(tracker.value, settings, init, overlap),
        SinkOptions(rrd, log, heatmaps, spawn, connect, out_mcap))
    summary = run_track_command(opts, progress)
    if summary_json:
        import json

        summary_json.parent.mkdir(parents=True, exist_ok=True)
        summary_json.write_text(json.dumps(summary, indent=1))
    if summary.get("interrupted"):
        raise typer.Exit(exit_code(summary["interrupted"]))


def _source(o: SourceOptions):
    """(frames, object name or None, label, total or None). A recording's frames come
    undistorted; live frames raw (so that --record keeps them so), ``_track_frames`` undistorts
    them after the recording tap."""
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


def run_track_command(o: TrackOptions, progress_factory) -> dict:
    """Assemble the parts, track, print and return the summary. A signal stops the loop with the
    files finished and the summary over the frames done (``interrupted`` names the signal)."""
    from oovpipe.evaluate.tracking import summarise
    from oovpipe.objects import load_object
    from oovpipe.pose.registry import make_stage

    frames, rec_object, label, total = _source(o.source)
    obj = load_object(o.source.object or rec_object or _no_object(o.source))
    heatmapper = o.networks.build(obj, o.switching.config(obj), str(o.source.rec or "the input"))
    stage = make_stage(o.stage.tracker, **o.stage.settings)
    con = Console()
    stream, rrd_path, sinks = None, None, []
    done: list = []              # the frames tracked, also when a signal stops the loop
    stopped: KeyboardInterrupt | None = None
    if o.sinks.log:
        from oovpipe.io.rerun_log import RerunLogger, open_recording

        if o.sinks.spawn or o.sinks.connect:
            stream = open_recording("spawn" if o.sinks.spawn else "connect")
        else:
            rrd_path = o.sinks.rrd or Path("runs") / f"{label}-{o.stage.tracker}-{heatmapper.label}.rrd"
            rrd_path.parent.mkdir(parents=True, exist_ok=True)
            stream = open_recording("save", str(rrd_path) + ".part")
    background = logger = None
    try:
        if stream is not None:
            logger = RerunLogger(stream, obj, log_heatmaps=o.sinks.log_heatmaps)
            if o.stage.overlap:
                from oovpipe.tracking import Background

                logger = background = Background(logger)
            sinks.append(logger)
        stopped = _track_frames(o, frames, heatmapper, stage, obj, sinks, label, total, progress_factory, done)
    except KeyboardInterrupt as e:   # before the first frame or after the loop: the files are finished all the same
        stopped = e
    finally:
        if background is not None:
            _close(background)
        elif logger is not None:
            logger.close()
        if stream is not None:
            stream.flush()
            stream.disconnect()
            if rrd_path is not None:
                os.replace(str(rrd_path) + ".part", rrd_path)
    if not done:
        if stopped is not None:
            raise stopped
        raise UserError(f"{o.source.rec or 'input'}: no frames were tracked")
    summary = summarise(done)
    summary.update({"input": str(o.source.rec or label), "model": heatmapper.label, "tracker": o.stage.tracker,
                    "object": obj.name, "rrd": str(rrd_path) if rrd_path else None})
    _print_summary(con, summary, f"{label} ({o.stage.tracker}, {heatmapper.label})")
    if stopped is not None:
        summary["interrupted"] = signal_name(stopped)
        con.print(f"stopped by {summary['interrupted']} after {len(done)}" + (f" of {total}" if total else "")
                  + " frames; the files hold the frames tracked")
    if rrd_path:
        con.print(f"wrote {rrd_path}; open it with: [bold]rerun {rrd_path}[/bold]")
    return summary


def _track_frames(o: TrackOptions, frames, heatmapper, stage, obj, sinks: list, label, total, progress_factory,
                  done: list) -> KeyboardInterrupt | None:
    """The loop with its MCAP sink and progress bar; each frame's result lands in ``done``.
    Returns the signal that stopped it (the MCAP file finished all the same), or None."""
    from oovpipe.io.undistort import undistort_frames
    from oovpipe.tracking import run_track

    stopped = None
    with contextlib.ExitStack() as stack:
        writer = None
        out = o.source.record or o.sinks.out_mcap
        if out is not None:
            from oovpipe.io.mcap_sink import EstimateSink, RecordingWriter

            writer = stack.enter_context(RecordingWriter(out, {"object": obj.name, "generator": "oovpipe track",
                                                               "model": heatmapper.label, "tracker": o.stage.tracker}))
            sinks = [*sinks, EstimateSink(writer)]
        if o.source.record is not None:
            frames = _recording(frames, writer)
        frames = undistort_frames(frames)   # once, in the source: every stage sees a pinhole camera
        bar = stack.enter_context(progress_factory())
        task = bar.add_task(f"track {label}", total=total, info="")

        def on_result(r):
            done.append(r)
            bar.update(task, advance=1, info=f"rot {r.error.rot_deg:.1f} deg" if r.error else "")

        try:
            run_track(frames, heatmapper, stage, obj, init=o.stage.init, sinks=sinks, on_result=on_result,
                      overlap=o.stage.overlap)
        except KeyboardInterrupt as e:
            stopped = e
    return stopped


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
    parts = [f"{k} {v:.1f}" for k, v in s["fps"].items() if v]
    ms = s["ms_per_frame"]
    con.print("fps: " + ", ".join(parts) + "  (ms/frame: " + ", ".join(f"{k} {v:.2f}" for k, v in ms.items()) + ")")
    con.print(f"re-initialisations: {s['reinits']}, lost-track events: {s['lost']}")
    if s.get("in_view_model_frames"):
        con.print(f"in-view model on {s['in_view_model_frames']} of {s['all']['frames']} frames"
                  + (f", beside the main model on {s['support_frames']}" if s.get("support_frames") else ""))


def _close(background) -> None:
    """Wait for the logging thread to log every frame handed to it, also after a second Ctrl-C."""
    while True:
        try:
            background.close()
            return
        except KeyboardInterrupt:
            continue


def _recording(frames, writer):
    """Pass frames through, writing each image (and the calibration once) to ``writer``."""
    first = True
    for f in frames:
        if first:
            writer.calibration(f.camera, f.timestamp)
            first = False
        writer.image(f.image, f.timestamp)
        yield f


def _no_object(o: SourceOptions) -> str:
    raise UserError(f"{o.rec or 'the input'}: the object is not recorded; pass --object chair|screen|keyboard|FILE.toml")
