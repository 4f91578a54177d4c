"""``oovpipe track``: its options, grouped by part (source, heatmapper, pose stage, sinks), over
``commands/track_run.py`` (one recording) and ``commands/fleet.py`` (several)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from oovpipe.commands.common import ModelDirs, Tracker, progress
from oovpipe.commands.track_run import SinkOptions, SourceOptions, TrackOptions, run_track_command
from oovpipe.config import PRESETS
from oovpipe.errors import exit_code


def _alias(name: str, what: str) -> str:
    return f"{what} Alias of --set {name}=VALUE."


def track(
    recs: Annotated[list[Path] | None, typer.Argument(
        metavar="RECORDINGS", show_default=False,
        help="MCAP recording(s) (or use --camera / --video): several, a folder of them or a quoted glob make a fleet: "
             "each one's outputs as alone, one table over all, and fleet.json beside them.")] = None,
    preset: Annotated[str, typer.Option(help=f"A whole composition: {' | '.join(PRESETS)} (default: s0.5, with the "
                                             "object's s1 while enough keypoints are in view and beside it in the "
                                             "close-ups, and the particle filter; s0.5-alone: s0.5 only; oracle: "
                                             "perfect heatmaps at s0.5). Settings come from the defaults, then the "
                                             "object's \\[tracking], then the preset, then --set and the flags.")] = "default",
    set_: Annotated[list[str] | None, typer.Option("--set", help="Any setting, NAME=VALUE (repeatable): the run's, "
                                                                 "the switching's or the pose stage's fields, nested ones "
                                                                 "dotted, e.g. --set particles=500, --set polish.iterations=5, "
                                                                 "--set pnp.min_confidence=0.3; an unknown name lists them all.")] = None,
    model: Annotated[str | None, typer.Option(help=_alias("model", "The main model: a name like s0.5 or hourglass_s0.5 "
                                                                   "(<object>_<name>.onnx in --models, OOVPIPE_MODELS "
                                                                   "or the shipped models) or a path."))] = None,
    in_view_model: Annotated[str | None, typer.Option(
        help=_alias("in_view_model", "The in-view model: a name, a path, none or auto (the object's s1)."))] = None,
    oracle: Annotated[bool | None, typer.Option(help=_alias("oracle", "Ground-truth Gaussians, not networks (upper "
                                                                      "bound), at the s the models name."),
                                                show_default=False)] = None,
    tracker: Annotated[Tracker | None, typer.Option(help=_alias("tracker", "Pose stage [default: particle]."),
                                                    show_default=False)] = None,
    rrd: Annotated[Path | None, typer.Option(help="Rerun file [default: runs/<rec>-<tracker>-<model>[-<settings that "
                                                  "differ from the preset's>].rrd]; RUN.json beside it holds the "
                                                  "resolved settings and the summary.")] = None,
    out_mcap: Annotated[Path | None, typer.Option(help="Also write the estimates (/oovpipe/estimate) to this MCAP, "
                                                       "with the settings and summary as metadata.")] = None,
    models: ModelDirs = None,
    particles: Annotated[int | None, typer.Option(min=1, help=_alias("particles", "Particle count [default: 1000]."))] = None,
    weighting: Annotated[str | None, typer.Option(help=_alias("weighting", "Particle weights: sum (the paper's sum "
                                                                           "of heatmap values) or loglik."))] = None,
    refine: Annotated[bool | None, typer.Option(
        help=_alias("refine", "Particle filter: polish each estimate by Newton steps on the heatmaps (default: when the "
                              "keypoints span 3D, and for a planar target while part of it is out of the frame on s < 1 "
                              "maps alone)."), show_default=False)] = None,
    corners: Annotated[bool | None, typer.Option(
        help=_alias("corners", "Particle filter: polish each estimate on a chessboard target's corners in the frame "
                               "(default: for an object with a \\[target])."), show_default=False)] = None,
    heatmaps: Annotated[bool, typer.Option(help="Log heatmaps to Rerun (--no-heatmaps: faster, smaller).")] = True,
    log: Annotated[bool, typer.Option(help="Log to Rerun at all (--no-log for timing).")] = True,
    init: Annotated[str | None, typer.Option(help=_alias("init", "Initial pose: pnp (from the first frame's "
                                                                 "heatmaps) or gt [default: pnp]."))] = None,
    spawn: Annotated[bool, typer.Option(help="Stream to a new Rerun viewer instead of a file.")] = False,
    connect: Annotated[bool, typer.Option(help="Stream to a running Rerun viewer.")] = False,
    camera: Annotated[int | None, typer.Option(help="Live camera index instead of a recording.")] = None,
    video: Annotated[Path | None, typer.Option(help="A video file instead of a recording.")] = None,
    calib: Annotated[Path | None, typer.Option(help="Calibration YAML (live input, or to override the recording's).")] = None,
    object: Annotated[str | None, typer.Option(help="Object, when the input does not name one.")] = None,
    record_to: Annotated[Path | None, typer.Option("--record", help="Live input: record frames and estimates to this MCAP.")] = None,
    image_topic: Annotated[str | None, typer.Option(help="Image topic (default: by schema).")] = None,
    max_frames: Annotated[int | None, typer.Option(help="Stop after this many frames.")] = None,
    threads: Annotated[int | None, typer.Option(min=1, help=_alias("threads", "ONNX Runtime threads per network "
                                                                             "[default: 1 with --overlap and logging, "
                                                                             "where the pose stage and the logger need "
                                                                             "the other core; 2 otherwise]."))] = None,
    seed: Annotated[int | None, typer.Option(help=_alias("seed", "Particle filter seed [default: 0]."))] = None,
    crop: Annotated[str | None, typer.Option(
        help=_alias("crop", "Network input: object (a square around the object under the previous pose) or centre "
                            "(the fixed centre square) [default: object]."))] = None,
    in_view_points: Annotated[int | None, typer.Option(
        min=1, help=_alias("in_view_points", "Keypoints in the frame that switch to the in-view model alone "
                                             "(default: the object's \\[tracking] in_view_points, or 4)."))] = None,
    close_up_weight: Annotated[float | None, typer.Option(
        min=0.0, help=_alias("close_up_weight", "Particle tracker, close-ups (fewer than in_view_points keypoints "
                                                "in the frame): both models run, and the in-view model's heatmap "
                                                "values count this many times beside the main one's; 0: the main "
                                                "model alone there [default: 2]."))] = None,
    hand_over: Annotated[int | None, typer.Option(
        min=0, help=_alias("hand_over", "From in_view_points keypoints in the frame, for this many counts more the "
                                        "main model's heatmaps still weigh beside the in-view model's (default: the "
                                        "object's \\[tracking] hand_over, or 0)."))] = None,
    overlap: Annotated[bool | None, typer.Option(help=_alias("overlap", "Read the next frame and run its networks, "
                                                                        "and log to Rerun, in threads beside the pose "
                                                                        "stage (the next frame's square then comes from "
                                                                        "the pose one frame older); --no-overlap: one "
                                                                        "thing at a time [default: on]."),
                                                 show_default=False)] = None,
    summary_json: Annotated[Path | None, typer.Option(help="Also write the summary alone as JSON here (a fleet's: "
                                                           "its fleet.json).")] = None,
    workers: Annotated[int | None, typer.Option(help="A fleet's recordings in this many local processes, each with "
                                                     "its own networks and cores / N ONNX Runtime threads [default: "
                                                     "one after another in this process].")] = None,
    ray: Annotated[bool, typer.Option("--ray", help="A fleet's recordings on Ray actors (pip install 'oovpipe\\[ray]'): "
                                                   "a new local Ray, or the cluster at --ray-address.")] = False,
    ray_address: Annotated[str | None, typer.Option(help="With --ray: the cluster's address (HOST:PORT of 'ray start "
                                                         "--head', or auto: the one the environment names).")] = None,
) -> None:
    """Track the camera pose through a recording (or a live camera) and log every step to Rerun.

    Examples: [bold]oovpipe track recordings/chair.mcap[/bold];
    [bold]oovpipe track recordings/chair.mcap --preset s0.5-alone[/bold];
    [bold]oovpipe track recordings/chair.mcap --set polish.iterations=5 --set particles=500[/bold];
    [bold]oovpipe track recordings/chair.mcap --model s1 --tracker optimise --set iterations=30[/bold];
    [bold]oovpipe track --camera 0 --calib cam.yaml --object chair --record runs/live.mcap[/bold];
    [bold]oovpipe track recordings/*.mcap --workers 2[/bold] (a fleet)
    """
    from oovpipe.settings import parse_settings
    from oovpipe.workers import check_workers

    recs = list(recs or [])
    if not recs and camera is None and video is None:
        raise typer.BadParameter("give a recording, --camera or --video")
    check_workers(workers)
    ray = ray or ray_address is not None
    from oovpipe.commands.fleet import names_several

    fleet = len(recs) > 1 or any(names_several(r) for r in recs) or bool(workers) or ray
    if fleet and (camera is not None or video is not None or record_to is not None or spawn or connect):
        raise typer.BadParameter("a fleet of recordings writes files: drop --camera, --video, --record, --spawn and --connect")
    rec = recs[0] if recs else None
    flags = {"model": model, "in_view_model": in_view_model, "oracle": oracle,
             "tracker": tracker.value if tracker else None, "particles": particles, "weighting": weighting,
             "refine": refine, "corners": corners, "init": init, "threads": threads, "seed": seed, "crop": crop,
             "in_view_points": in_view_points, "close_up_weight": close_up_weight, "hand_over": hand_over,
             "overlap": overlap}
    settings = {k: v for k, v in flags.items() if v is not None}
    settings.update(parse_settings(set_ or []))
    opts = TrackOptions(SourceOptions(rec, camera, video, calib, object, record_to, image_topic, max_frames),
                        preset, settings, SinkOptions(rrd, log, heatmaps, spawn, connect, out_mcap),
                        tuple(models or ()))
    if fleet:
        from oovpipe.commands.fleet import track_fleet

        raise typer.Exit(track_fleet(opts, recs, workers, ray, ray_address, summary_json))
    summary = run_track_command(opts, progress)
    if summary_json:
        import json

        summary_json.parent.mkdir(parents=True, exist_ok=True)
        summary_json.write_text(json.dumps(summary, indent=1))
    if summary.get("interrupted"):
        raise typer.Exit(exit_code(summary["interrupted"]))


