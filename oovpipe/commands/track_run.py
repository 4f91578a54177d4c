"""What ``oovpipe track`` runs for one recording (or a live camera): the options, grouped by part
(source, heatmapper, pose stage, sinks), and the assembly of those parts around the tracking loop,
its outputs and its summary; ``commands/fleet.py`` runs it for many."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console
from rich.table import Table

from oovpipe.errors import UserError, signal_name
from oovpipe.io.files import write_json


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
    label: str | None = None           # the run's name in output files [default: the recording's stem]


@dataclass(frozen=True)
class SinkOptions:
    """Rerun (a file, a spawned or a running viewer, or none) and an MCAP of the estimates."""

    rrd: Path | None = None
    log: bool = True
    log_heatmaps: bool = True
    spawn: bool = False
    connect: bool = False
    out_mcap: Path | None = None
    folder: Path = Path("runs")        # where the default .rrd name goes


@dataclass(frozen=True)
class TrackOptions:
    """The source, the preset and the settings over it (``oovpipe.config``), the sinks, and the
    folders searched first for model names (``--models``)."""

    source: SourceOptions = SourceOptions()
    preset: str = "default"
    settings: dict = field(default_factory=dict)
    sinks: SinkOptions = SinkOptions()
    models: tuple[Path, ...] = ()


def _source(o: SourceOptions):
    """(frames, object name or None, label, total or None). A recording's frames come
    undistorted; live frames raw (so that --record keeps them so), ``_track_frames`` undistorts
    them after the recording tap."""
    from oovpipe.io.calibration import load_calibration

    cam = load_calibration(o.calib) if o.calib else None
    if o.rec is not None:
        from oovpipe.io.mcap_source import McapSource

        src = McapSource(o.rec, image_topic=o.image_topic, camera=cam, max_frames=o.max_frames)
        return src, src.object_name, o.label or o.rec.stem, len(src)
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
    """Resolve the settings, assemble the tracker, track, print and return the summary, and write
    the run's record (``RUN.json`` beside ``RUN.rrd``, metadata of ``--out-mcap``). A signal stops
    the loop with the files finished and the summary over the frames done (``interrupted`` names
    the signal)."""
    return track_recording(o, progress_factory)[0]


def track_recording(o: TrackOptions, progress_factory, networks: dict | None = None, con: Console | None = None,
                    object_must_be: str | None = None) -> tuple[dict, list]:
    """``run_track_command``'s work, returning the summary and each frame's ``FrameResult`` (a
    fleet pools them); ``networks``: loaded networks to take and add to (``Tracker``); ``con``:
    where the summary is printed; ``object_must_be``: an object the recording must name, if it
    names one (a fleet's ``--object``)."""
    from dataclasses import replace

    from oovpipe.config import resolve
    from oovpipe.evaluate.tracking import summarise
    from oovpipe.objects import load_object
    from oovpipe.tracking import Tracker as Loop

    frames, rec_object, label, total = _source(o.source)
    if object_must_be is not None and rec_object is not None and rec_object != object_must_be:
        raise UserError(f"{o.source.rec}: the recording is of {rec_object!r}, not --object {object_must_be!r}; "
                        "track it apart, or drop --object")
    object_name = o.source.object or rec_object or _no_object(o.source)
    obj = load_object(object_name)
    cfg = resolve(obj, o.preset, o.settings)
    if cfg.threads is None:
        cfg = replace(cfg, threads=1 if cfg.overlap and o.sinks.log else 2)
    tracker = Loop(obj, config=cfg, models=o.models, where=str(o.source.rec or "the input"), networks=networks)
    con = con or Console()
    rrd_path, sinks = None, []
    if o.sinks.log:
        from oovpipe.io.rerun_log import RerunSink

        if not (o.sinks.spawn or o.sinks.connect):
            rrd_path = o.sinks.rrd or _default_rrd(label, obj, o.preset, cfg, tracker.heatmapper.label, con,
                                                   o.sinks.folder)
        sinks.append(RerunSink(rrd_path, spawn=o.sinks.spawn, connect=o.sinks.connect, heatmaps=o.sinks.log_heatmaps,
                               background=cfg.overlap))
    record = run_record(o, object_name, cfg, tracker)
    done: list = []              # the frames tracked, also when a signal stops the loop
    stopped: KeyboardInterrupt | None = None
    try:
        for sink in sinks:
            sink.open(obj)
        stopped = _track_frames(o, frames, tracker, cfg, sinks, label, total, progress_factory, done, record)
    except KeyboardInterrupt as e:   # before the first frame or after the loop: the files are finished all the same
        stopped = e
    finally:
        for sink in sinks:
            sink.close()
    if not done:
        if stopped is not None:
            raise stopped
        raise UserError(f"{o.source.rec or 'input'}: no frames were tracked")
    summary = summarise(done)
    summary.update({"input": str(o.source.rec or label), "model": tracker.heatmapper.label, "tracker": cfg.tracker,
                    "object": obj.name, "rrd": str(rrd_path) if rrd_path else None})
    _print_summary(con, summary, f"{label} ({cfg.tracker}, {tracker.heatmapper.label})")
    if stopped is not None:
        summary["interrupted"] = signal_name(stopped)
        con.print(f"stopped by {summary['interrupted']} after {len(done)}" + (f" of {total}" if total else "")
                  + " frames; the files hold the frames tracked")
    if rrd_path:
        write_json(rrd_path.with_suffix(".json"), {**record, "summary": summary})
        con.print(f"wrote {rrd_path} and {rrd_path.with_suffix('.json')}; open it with: [bold]rerun {rrd_path}[/bold]")
    return summary, done


def run_record(o: TrackOptions, object_name: str, cfg, tracker) -> dict:
    """What a run was: oovpipe's version, the command line, the input, the object, each network's
    file and sha256, the preset and the resolved settings."""
    import sys
    from importlib.metadata import PackageNotFoundError, version

    from oovpipe.nn.provenance import file_sha256  # (no torch there)

    try:
        ours = version("oovpipe")
    except PackageNotFoundError:
        ours = "unknown"
    nets = []
    for role, net in (("main", tracker.heatmapper.main), ("in_view", tracker.heatmapper.in_view)):
        if net is None:
            continue
        path = getattr(net, "path", None)
        nets.append({"role": role, "s": net.s, "N": net.N, "path": str(Path(path).resolve()) if path else None,
                     "sha256": file_sha256(path, 64) if path else None, "kind": type(net).__name__})
    return {"oovpipe": ours, "command": ["oovpipe", *sys.argv[1:]], "input": str(o.source.rec or "live"),
            "object": object_name, "object_keypoints": list(tracker.object.keypoint_names), "preset": o.preset,
            "settings_given": {k: v for k, v in o.settings.items()}, "networks": nets, "config": cfg.as_dict()}


def _default_rrd(label: str, obj, preset: str, cfg, nets: str, con: Console, folder: Path = Path("runs")) -> Path:
    """``runs/<rec>-<tracker>-<networks>[-<name=value>...].rrd``: every setting that differs from
    the preset's own; the same name means the same settings, and replacing it is said aloud."""
    import hashlib

    from oovpipe.config import differences, resolve

    base = resolve(obj, preset, {"tracker": cfg.tracker})
    skip = ("model=", "in_view_model=", "oracle=", "threads=")
    diffs = [d for d in differences(cfg, base) if not d.startswith(skip)]
    tail = "-".join(diffs)
    if len(tail) > 80:
        tail = hashlib.sha256(tail.encode()).hexdigest()[:10]
    path = folder / (f"{label}-{cfg.tracker}-{nets}" + (f"-{tail}" if tail else "") + ".rrd")
    if path.exists():
        con.print(f"replacing {path} (a run of the same recording with the same settings; --rrd names another file)")
    return path


def _track_frames(o: TrackOptions, frames, tracker, cfg, sinks: list, label, total, progress_factory, done: list,
                  record: dict) -> KeyboardInterrupt | None:
    """The loop with its MCAP sink and progress bar; each frame's result lands in ``done``.
    Returns the signal that stopped it (the MCAP file finished all the same), or None."""
    import json

    from oovpipe.io.undistort import undistort_frames

    stopped = None
    with contextlib.ExitStack() as stack:
        writer = None
        out = o.source.record or o.sinks.out_mcap
        if out is not None:
            from oovpipe.io.mcap_sink import EstimateSink, RecordingWriter

            writer = stack.enter_context(RecordingWriter(out, {"object": tracker.object.name, "generator": "oovpipe track",
                                                               "model": tracker.heatmapper.label, "tracker": cfg.tracker}))
            writer.add_metadata("oovpipe.track", {k: json.dumps(v, default=str) for k, v in record.items()})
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
            tracker.run(frames, sinks, on_result, overlap=cfg.overlap)
        except KeyboardInterrupt as e:
            stopped = e
        if writer is not None and done:
            from oovpipe.evaluate.tracking import summarise

            writer.add_metadata("oovpipe.summary", {"summary": json.dumps(summarise(done), default=str)})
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
