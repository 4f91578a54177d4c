"""The ``oovpipe`` command line: thin typer commands over the library."""

from __future__ import annotations

import logging
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from typer.core import TyperGroup

from oovpipe.errors import UserError, exit_code, signal_name


class _Group(TyperGroup):
    """Turns a ``UserError`` from any command into one red line and exit code 2, never a traceback;
    Ctrl-C or SIGTERM (after the command has finished its outputs and said what it kept) into
    one line and the shell's code for the signal (130, 143)."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except UserError as e:
            typer.secho(f"error: {e}", fg="red", err=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt as e:
            typer.secho(f"interrupted ({signal_name(e)})", fg="yellow", err=True)
            raise typer.Exit(exit_code(e)) from None


app = typer.Typer(cls=_Group, add_completion=False, no_args_is_help=True, rich_markup_mode="rich",
                  help="Camera pose of a known object from close-up views: heatmap CNN with out-of-view "
                       "points (Moolan-Feroze & Calway), particle filter / optimiser / PnP, MCAP in, Rerun out.")


class Arch(StrEnum):
    renet = "renet"
    hourglass = "hourglass"


class NetSize(StrEnum):
    lite = "lite"
    paper = "paper"
    tiny = "tiny"


class Trajectory(StrEnum):
    approach = "approach"
    orbit = "orbit"
    handheld = "handheld"


class Tracker(StrEnum):
    particle = "particle"
    optimise = "optimise"
    pnp = "pnp"


@app.callback()
def main(verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Debug logging.")] = False) -> None:
    logging.basicConfig(level=logging.DEBUG if verbose else logging.WARNING, format="%(levelname)s: %(message)s")
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        from oovpipe.errors import raise_terminated

        signal.signal(signal.SIGTERM, raise_terminated)   # kill stops a run as Ctrl-C does



def _progress():
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    TextColumn("{task.fields[info]}"))


@app.command()
def train(
    object: Annotated[str, typer.Argument(help="Built-in object (chair, screen, keyboard, chessboard) or a TOML file.")],
    s: Annotated[float, typer.Option("--s", help="Label scale s of eq. 2 (1, 0.5, 0.33, 0.25).")] = 0.5,
    arch: Annotated[Arch, typer.Option(help="Network architecture.")] = Arch.renet,
    config: Annotated[NetSize, typer.Option(help="Network size: lite (N=128, width 1/4) or paper (N=256).")] = NetSize.lite,
    data: Annotated[str, typer.Option(help="'synth' (rendered on the fly) or a COCO keypoints JSON.")] = "synth",
    steps: Annotated[int, typer.Option(help="Optimiser steps.")] = 3000,
    batch: Annotated[int, typer.Option(help="Batch size (per process under torchrun).")] = 16,
    lr: Annotated[float, typer.Option(help="Peak learning rate of the one-cycle schedule.")] = 2e-3,
    sigma: Annotated[float, typer.Option(help="Label Gaussian sigma, heatmap px at N=128.")] = 4.0,
    full_views: Annotated[int, typer.Option(help="Rendered full views in the cache (80% train, 20% val).")] = 2000,
    seed: Annotated[int, typer.Option(help="Seed for data and weights.")] = 0,
    threads: Annotated[int, typer.Option(help="torch CPU threads.")] = 2,
    device: Annotated[str, typer.Option(help="torch device: cpu or cuda.")] = "cpu",
    val_every: Annotated[int, typer.Option(help="Validate and checkpoint every K steps.")] = 250,
    out: Annotated[Path | None, typer.Option(help="Checkpoint path [default: checkpoints/OBJECT[_hourglass]_sS.pt].")] = None,
    resume: Annotated[bool, typer.Option(help="Resume from OUT if it exists.")] = True,
    picture: Annotated[Path | None, typer.Option(help="Write a PNG of the first batch (image beside heatmaps).")] = None,
    init_from: Annotated[Path | None, typer.Option(help="Start from this checkpoint's weights where shapes fit.")] = None,
    full_circle: Annotated[bool, typer.Option(help="Views from all azimuths, not only the object's [views] envelope.")] = False,
    close_fraction: Annotated[float, typer.Option(min=0.0, max=1.0, help="Share of views rendered from close range.")] = 0.0,
    close_distance: Annotated[tuple[float, float], typer.Option(help="Close views: NEAR FAR distance, diameters.")] = (0.45, 1.0),
    stop_at: Annotated[int | None, typer.Option(help="End this run at step K (schedule of --steps kept; resumable).")] = None,
    precision: Annotated[str, typer.Option(help="auto (bf16 where the CPU/GPU has it natively, else fp32), fp32 or bf16.")] = "auto",
    camera_look: Annotated[bool, typer.Option(help="Make each sample look taken by a real camera (gray sensor, exposure, "
                                                   "vignetting, noise, blur, JPEG, glare, a hand over the edge).")] = False,
) -> None:
    """Train a heatmap network on synthetic views (or COCO-labelled photos).

    Example: [bold]oovpipe train chair --s 0.5 --steps 3000[/bold]; under DDP:
    [bold]torchrun --nproc-per-node 2 -m oovpipe train chair --s 0.5[/bold]
    """
    from oovpipe.models import default_model_name
    from oovpipe.nn.train import TrainConfig
    from oovpipe.nn.train import train as run_train

    cfg = TrainConfig(object=object, s=s, arch=arch.value, config=config.value, data=data, steps=steps, batch=batch,
                      lr=lr, sigma=sigma, full_views=full_views, seed=seed, threads=threads, device=device,
                      val_every=val_every, init_from=str(init_from) if init_from else None,
                      full_circle=full_circle, close_fraction=close_fraction, precision=precision,
                      close_distance=close_distance, camera_look=camera_look)
    out = out or Path("checkpoints") / (default_model_name(Path(object).stem, s, arch.value) + ".pt")
    with _progress() as bar:
        task = bar.add_task(f"train {out.name}", total=steps, info="")

        def show(row):
            val = {k[4:]: round(v, 3) for k, v in row.items() if k.startswith("val_")}
            bar.update(task, completed=row["step"], info=f"loss {row['loss']:.4f} " + (str(val) if val else ""))

        result = run_train(cfg, out, resume=resume, progress=show, picture=picture, stop_at=stop_at)
    if result.get("interrupted"):
        typer.echo(f"stopped at step {result['step']} of {steps}: saved {out}; the same command resumes it")
        raise typer.Exit(exit_code(result["interrupted"]))
    if result["history"]:
        typer.echo(f"saved {out} ({result['elapsed_s']:.0f} s); last validation: {result['history'][-1]}")


@app.command()
def export(
    ckpt: Annotated[Path, typer.Argument(help="Checkpoint from 'oovpipe train'.", exists=True, dir_okay=False)],
    out: Annotated[Path, typer.Argument(help="ONNX file to write, e.g. models/chair_s0.5.onnx.")],
    recipe: Annotated[str | None, typer.Option(help="The justfile recipe that makes OUT, kept in its provenance.")] = None,
) -> None:
    """Export a checkpoint to ONNX with its metadata (object, keypoints, s, N, M, arch, data, and the
    provenance: every training run behind it, its steps, time and starting checkpoint).

    Example: [bold]oovpipe export checkpoints/chair_s0.5.pt models/chair_s0.5.onnx[/bold]
    """
    from oovpipe.nn.export import export as run_export

    info = run_export(ckpt, out, recipe=recipe)
    typer.echo(f"wrote {out} (ONNX Runtime vs torch max |diff| {info['max_abs_diff']:.1e}; "
               f"object {info['object']}, s {info['s']}, N {info['N']}, arch {info['arch']}, "
               f"steps {info['total_steps']} in all)")


@app.command()
def synth(
    object: Annotated[str, typer.Argument(help="Built-in object (chair, screen, keyboard, chessboard) or a TOML file.")],
    out: Annotated[Path, typer.Option(help="MCAP file to write.")],
    trajectory: Annotated[Trajectory, typer.Option(help="Camera path.")] = Trajectory.approach,
    frames: Annotated[int, typer.Option(min=1, help="Number of frames (30 fps).")] = 300,
    seed: Annotated[int, typer.Option(help="Seed of trajectory, background and noise.")] = 0,
    width: Annotated[int, typer.Option(min=16)] = 640,
    height: Annotated[int, typer.Option(min=16)] = 480,
    closest: Annotated[float | None, typer.Option(min=0.05, help="Nearest camera distance, object diameters "
                                                  "[default: 0.5 approach / handheld, 0.45 orbit].")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
) -> None:
    """Render a synthetic recording with ground truth (640x480, 30 fps, test backgrounds).

    Example: [bold]oovpipe synth chair --out recordings/chair.mcap --seed 1[/bold]
    """
    import numpy as np

    from oovpipe.objects import load_object
    from oovpipe.synth.sequence import synthesize

    if out.exists() and not overwrite:
        raise UserError(f"{out} exists; pass --overwrite to replace it")
    obj = load_object(object)
    done = [0]
    try:
        with _progress() as bar:
            task = bar.add_task(f"render {out.name}", total=frames, info="")

            def show(i):
                done[0] = i + 1
                bar.update(task, completed=i + 1)

            vis = synthesize(obj, out, trajectory.value, frames, seed, width, height, progress=show, closest=closest)
    except KeyboardInterrupt:
        typer.echo(f"wrote {out}: {done[0]} of {frames} frames (stopped), a finished recording")
        raise
    v = np.array(vis)
    typer.echo(f"wrote {out}: {frames} frames, {out.stat().st_size / 1e6:.1f} MB, visible fraction "
               f"{v.min():.2f}-{v.max():.2f}, below 0.4 in {100 * (v < 0.4).mean():.0f}% of frames")


@app.command()
def zoom(
    photo: Annotated[Path, typer.Argument(help="A photo of the object (raw, as the camera took it).")],
    calib: Annotated[Path, typer.Option(help="Calibration of the camera that took it (OpenCV or ROS YAML).")],
    out: Annotated[Path, typer.Option(help="MCAP file to write.")],
    object: Annotated[str, typer.Option(help="Object in the photo (built-in or TOML file).")] = "chessboard",
    labels: Annotated[Path | None, typer.Option(help="COCO keypoints JSON labelling the photo [default: the "
                                                     "object's target labels it by its corners].")] = None,
    frames: Annotated[int, typer.Option(min=2, help="Number of frames (30 fps).")] = 150,
    seed: Annotated[int, typer.Option(help="Seed of the zoom's target point and turn.")] = 0,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
) -> None:
    """A real-pixel approach recording from one photo: frames zoom in on the object step by step
    (each a crop turned about the principal point, an exact pinhole camera with its own K), with
    exact ground truth, until about a quarter of it is in view.

    Example: [bold]oovpipe zoom photos/photo06.jpg --calib cal.yaml --out runs/zoom06.mcap[/bold]
    """
    import numpy as np

    from oovpipe.io.calibration import load_calibration
    from oovpipe.io.photos import label_photo
    from oovpipe.objects import load_object
    from oovpipe.synth.photo_approach import write_zoom_recording

    if out.exists() and not overwrite:
        raise UserError(f"{out} exists; pass --overwrite to replace it")
    obj = load_object(object)
    camera = load_calibration(calib)
    ph = label_photo(photo, camera, obj, labels)
    with _progress() as bar:
        task = bar.add_task(f"zoom {out.name}", total=frames, info="")
        vis = write_zoom_recording(ph, camera, obj, out, frames, seed, progress=lambda i: bar.update(task, completed=i + 1))
    v = np.array(vis)
    typer.echo(f"wrote {out}: {frames} frames, {out.stat().st_size / 1e6:.1f} MB, visible fraction {v.min():.2f}-{v.max():.2f}")


@app.command()
def inspect(rec: Annotated[Path, typer.Argument(help="MCAP recording.")]) -> None:
    """Topics, schemas, message counts, duration, calibration and object of a recording.

    Example: [bold]oovpipe inspect recordings/chair.mcap[/bold]
    """
    from rich.console import Console
    from rich.table import Table

    from oovpipe.io.mcap_source import McapSource
    from oovpipe.io.undistort import describe

    src = McapSource(rec)
    t = Table(title=str(rec))
    for c in ("topic", "schema", "encoding", "messages", "duration s"):
        t.add_column(c)
    for info in src.topics:
        dur = (info.last_ns - info.first_ns) / 1e9 if info.count else 0.0
        t.add_row(info.topic, info.schema, info.encoding, str(info.count), f"{dur:.2f}")
    con = Console()
    con.print(t)
    cam = src.calibration
    con.print(f"calibration: {cam.width}x{cam.height}, fx {cam.K[0, 0]:.1f} fy {cam.K[1, 1]:.1f} "
              f"cx {cam.K[0, 2]:.1f} cy {cam.K[1, 2]:.1f}, distortion {describe(cam)}"
              + ("; frames are undistorted when read" if cam.distortion is not None else ""), soft_wrap=True)
    con.print(f"object: {src.object_name or 'not recorded (pass --object)'}; image topic {src.image_info.topic}; "
              f"ground truth: {'yes' if src.has_ground_truth else 'no'}")
    for k, v in src.metadata.items():
        con.print(f"metadata {k}: {v}")
    if src.truncated:
        con.print("[yellow]warning: the file is truncated; frames after the break are lost[/yellow]")


def _rerun_target(rrd: Path | None, spawn: bool, connect: bool, default: Path) -> tuple[str, Path | None]:
    if spawn and connect:
        raise typer.BadParameter("give --spawn or --connect, not both")
    if spawn:
        return "spawn", None
    if connect:
        return "connect", None
    return "save", rrd or default


@app.command()
def replay(
    rec: Annotated[Path, typer.Argument(help="MCAP recording.")],
    rrd: Annotated[Path | None, typer.Option(help="Rerun file to write [default: REC.rrd beside the input's name in runs/].")] = None,
    realtime: Annotated[bool, typer.Option(help="Pace frames at the recorded rate.")] = False,
    spawn: Annotated[bool, typer.Option(help="Stream to a new Rerun viewer instead of a file.")] = False,
    connect: Annotated[bool, typer.Option(help="Stream to a running Rerun viewer.")] = False,
    image_topic: Annotated[str | None, typer.Option(help="Image topic (default: by schema).")] = None,
    object: Annotated[str | None, typer.Option(help="Object, when the recording does not name one.")] = None,
    max_frames: Annotated[int | None, typer.Option(help="Stop after this many frames.")] = None,
) -> None:
    """Log a recording's frames, camera and ground-truth pose to Rerun.

    Example: [bold]oovpipe replay recordings/chair.mcap --rrd runs/chair-replay.rrd[/bold]; then [bold]rerun runs/chair-replay.rrd[/bold]
    """
    import time

    from oovpipe.io.mcap_source import McapSource
    from oovpipe.io.rerun_log import RerunLogger, open_recording
    from oovpipe.objects import load_object

    src = McapSource(rec, image_topic=image_topic, max_frames=max_frames)
    obj = load_object(object or src.object_name or "chair")
    target, path = _rerun_target(rrd, spawn, connect, Path("runs") / f"{rec.stem}-replay.rrd")
    if path:
        path.parent.mkdir(parents=True, exist_ok=True)
    stream = open_recording(target, str(path) if path else None)
    logger = RerunLogger(stream, obj, log_heatmaps=False)
    start, t0, n = None, time.monotonic(), 0
    try:
        with _progress() as bar:
            task = bar.add_task("replay", total=len(src), info="")
            for frame in src:
                if realtime:
                    start = frame.timestamp if start is None else start
                    time.sleep(max(0.0, (frame.timestamp - start) / 1e9 - (time.monotonic() - t0)))
                logger.log_frame(frame, None, None, {}, None, None, {})
                n += 1
                bar.advance(task)
    except KeyboardInterrupt as e:
        stopped = e
    else:
        stopped = None
    finally:
        stream.flush()
        stream.disconnect()
    where = f"wrote {path}" if path else "sent"
    typer.echo(f"{where}: {n} of {len(src)} frames" + (" (stopped)" if stopped else "")
               + (f"; open it with: rerun {path}" if path else ""))
    if stopped:
        raise stopped


@app.command()
def record(
    out: Annotated[Path, typer.Option(help="MCAP file to write.")],
    calib: Annotated[Path, typer.Option(help="Calibration: OpenCV or ROS camera_info YAML.")],
    camera: Annotated[int | None, typer.Option(help="Camera index (OpenCV).")] = None,
    video: Annotated[Path | None, typer.Option(help="A video file instead of a camera.")] = None,
    images: Annotated[Path | None, typer.Option(help="A folder of images instead of a camera.")] = None,
    object: Annotated[str | None, typer.Option(help="Object in view, stored in the metadata.")] = None,
    max_frames: Annotated[int | None, typer.Option(help="Stop after this many frames.")] = None,
    ground_truth: Annotated[bool, typer.Option(help="With an --object whose [target] labels itself (chessboard): "
                                                    "write each frame's pose from the target's corners where found.")] = False,
) -> None:
    """Record a camera, a video file or an image folder to MCAP (images + calibration).
    The raw images are kept with the calibration's distortion coefficients (plumb_bob or
    rational_polynomial); readers undistort them. Ctrl-C stops and still leaves a valid, finished file.

    Example: [bold]oovpipe record --camera 0 --calib cam.yaml --out runs/desk.mcap --object screen[/bold]
    """
    from oovpipe.io.calibration import load_calibration
    from oovpipe.io.mcap_sink import RecordingWriter, check_recordable

    cam = load_calibration(calib)
    check_recordable(cam, str(calib))
    labeller = None
    if ground_truth:
        import cv2

        from oovpipe.io.photos import chessboard_pose
        from oovpipe.io.undistort import Undistorter
        from oovpipe.objects import load_object

        target = load_object(object) if object else None
        if target is None or target.target_corners is None:
            raise UserError(f"--ground-truth needs an --object with a [target] that labels itself (chessboard), "
                            f"not {object!r}")
        und = Undistorter(cam)

        def labeller(image):
            found = chessboard_pose(cv2.cvtColor(und(image), cv2.COLOR_RGB2GRAY), target, cam.K)
            return None if found is None else found[0]
    frames = _live_frames(camera, video, images, cam, max_frames)
    meta = {"generator": "oovpipe record", "source": str(camera if camera is not None else video or images)}
    if object:
        meta["object"] = object
    n = labelled = 0
    stopped = False
    with RecordingWriter(out, meta) as w, _progress() as bar:
        task = bar.add_task(f"record {out.name}", total=max_frames, info="Ctrl-C to stop")
        w.calibration(cam, 0)
        try:
            for f in frames:
                pose = labeller(f.image) if labeller else None
                if pose is not None:
                    w.pose(pose, f.timestamp)
                    labelled += 1
                w.image(f.image, f.timestamp)
                n += 1
                bar.advance(task)
        except KeyboardInterrupt:   # the way to stop a camera: exit 0 with the file finished
            stopped = True
    typer.echo(f"wrote {out}: {n} frames" + (f", {labelled} with the target's pose" if ground_truth else "")
               + (" (stopped)" if stopped else ""))


def _live_frames(camera, video, images, cam, max_frames):
    from oovpipe.io.capture import folder_frames, video_frames

    given = [x is not None for x in (camera, video, images)]
    if sum(given) != 1:
        raise typer.BadParameter("give exactly one of --camera, --video, --images")
    # raw frames: a recording keeps what the camera saw, with the coefficients beside it
    if images is not None:
        return folder_frames(images, cam, max_frames=max_frames, undistort=False)
    return video_frames(camera if camera is not None else str(video), cam, max_frames, undistort=False)


@app.command()
def track(
    rec: Annotated[Path | None, typer.Argument(help="MCAP recording (or use --camera / --video).")] = None,
    model: Annotated[str, typer.Option(help="Model: a name like s0.5 or hourglass_s0.5 (models/<object>_<name>.onnx) or a path.")] = "s0.5",
    tracker: Annotated[Tracker, typer.Option(help="Pose stage.")] = Tracker.particle,
    rrd: Annotated[Path | None, typer.Option(help="Rerun file [default: runs/<rec>-<tracker>-<model>.rrd].")] = None,
    out_mcap: Annotated[Path | None, typer.Option(help="Also write the estimates (/oovpipe/estimate) to this MCAP.")] = None,
    particles: Annotated[int, typer.Option(min=1, help="Particle count (particle tracker).")] = 1000,
    weighting: Annotated[str, typer.Option(help="Particle weights: sum (the paper's sum of heatmap values) or loglik.")] = "sum",
    refine: Annotated[bool | None, typer.Option(
        help="Particle filter: polish each estimate by Newton steps on the heatmaps (default: when the keypoints are not coplanar).",
        show_default=False)] = None,
    corners: Annotated[bool | None, typer.Option(
        help="Particle filter: polish each estimate on a chessboard target's corners in the frame (default: for an "
             "object with a [target]).", show_default=False)] = None,
    heatmaps: Annotated[bool, typer.Option(help="Log heatmaps to Rerun (--no-heatmaps: faster, smaller).")] = True,
    log: Annotated[bool, typer.Option(help="Log to Rerun at all (--no-log for timing).")] = True,
    init: Annotated[str, typer.Option(help="Initial pose: pnp (from the first frame's heatmaps) or gt.")] = "pnp",
    oracle: Annotated[bool, typer.Option(help="Ground-truth Gaussians, not a network (upper bound), at the s --model names.")] = False,
    spawn: Annotated[bool, typer.Option(help="Stream to a new Rerun viewer instead of a file.")] = False,
    connect: Annotated[bool, typer.Option(help="Stream to a running Rerun viewer.")] = False,
    camera: Annotated[int | None, typer.Option(help="Live camera index instead of a recording.")] = None,
    video: Annotated[Path | None, typer.Option(help="A video file instead of a recording.")] = None,
    calib: Annotated[Path | None, typer.Option(help="Calibration YAML (live input, or to override the recording's).")] = None,
    object: Annotated[str | None, typer.Option(help="Object, when the input does not name one.")] = None,
    record_to: Annotated[Path | None, typer.Option("--record", help="Live input: record frames and estimates to this MCAP.")] = None,
    image_topic: Annotated[str | None, typer.Option(help="Image topic (default: by schema).")] = None,
    max_frames: Annotated[int | None, typer.Option(help="Stop after this many frames.")] = None,
    threads: Annotated[int, typer.Option(help="ONNX Runtime threads.")] = 2,
    seed: Annotated[int, typer.Option(help="Particle filter seed.")] = 0,
    crop: Annotated[str, typer.Option(
        help="Network input: object (a square around the object under the previous pose) or centre (the fixed centre square).")] = "object",
    in_view_model: Annotated[str, typer.Option(
        help="A second model (e.g. s1) for the frames where at least --in-view-points keypoints lie in the frame "
             "under the previous pose; --model's on the others (close-ups). auto: the object's s1 model when "
             "--model names a shipped one with s < 1 (not with --oracle); none: --model's alone.")] = "auto",
    in_view_points: Annotated[int | None, typer.Option(
        min=1, help="Keypoints in the frame that switch to --in-view-model alone (default: the object's, "
                    "[tracking] in_view_points in its TOML; 4, the keyboard 6).")] = None,
    close_up_weight: Annotated[float, typer.Option(
        min=0.0, help="Particle tracker, close-ups (fewer than --in-view-points keypoints in the frame): both models "
                      "run, and --in-view-model's heatmap values count this many times beside --model's in the "
                      "particle weights; 0: --model's alone there.")] = 2.0,
    summary_json: Annotated[Path | None, typer.Option(help="Write the summary as JSON here.")] = None,
) -> None:
    """Track the camera pose through a recording (or a live camera) and log every step to Rerun.

    Examples: [bold]oovpipe track recordings/chair.mcap[/bold];
    [bold]oovpipe track recordings/chair.mcap --model s1 --tracker optimise[/bold];
    [bold]oovpipe track recordings/chair.mcap --in-view-model none[/bold] (s0.5 alone;
    by default s1 runs while 4+ keypoints are in view, and beside s0.5 in the close-ups);
    [bold]oovpipe track --camera 0 --calib cam.yaml --object chair --record runs/live.mcap[/bold]
    """
    from oovpipe.pipeline import TrackOptions, run_track_command

    if weighting not in ("sum", "loglik"):
        raise typer.BadParameter("--weighting must be sum or loglik")
    if init not in ("pnp", "gt"):
        raise typer.BadParameter("--init must be pnp or gt")
    from oovpipe.track import CROPS

    if crop not in CROPS:
        raise typer.BadParameter(f"--crop must be one of {', '.join(CROPS)}")
    if rec is None and camera is None and video is None:
        raise typer.BadParameter("give a recording, --camera or --video")
    opts = TrackOptions(rec=rec, model=model, tracker=tracker.value, rrd=rrd, out_mcap=out_mcap, particles=particles,
                        weighting=weighting, refine=refine, corners=corners,
                        log_heatmaps=heatmaps, log=log, init=init, oracle=oracle, spawn=spawn, connect=connect,
                        camera=camera, video=video, calib=calib, object=object, record=record_to,
                        image_topic=image_topic, max_frames=max_frames, threads=threads, seed=seed, crop=crop,
                        in_view_model=in_view_model, in_view_points=in_view_points, close_up_weight=close_up_weight)
    summary = run_track_command(opts, _progress)
    if summary_json:
        import json

        summary_json.parent.mkdir(parents=True, exist_ok=True)
        summary_json.write_text(json.dumps(summary, indent=1))
    if summary.get("interrupted"):
        raise typer.Exit(exit_code(summary["interrupted"]))


@app.command()
def label(
    photos: Annotated[Path, typer.Argument(help="Folder of photos of a self-labelling target (a printed chessboard).")],
    calib: Annotated[Path, typer.Option(help="Calibration of the camera that took them (OpenCV or ROS YAML).")],
    out: Annotated[Path, typer.Option(help="COCO keypoints JSON to write.")],
    object: Annotated[str, typer.Option(help="Object with a [target] (built-in chessboard or a TOML file).")] = "chessboard",
    split: Annotated[float | None, typer.Option(min=0.0, max=1.0, help="Also write OUT-train.json / OUT-test.json "
                                                                  "with this share of the photos for training.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the split.")] = 0,
) -> None:
    """Label photos of a printed target by its own corners: each photo's pose from its inner corners
    (undistorted, findChessboardCorners, IPPE), then every keypoint of the object projected, in view
    or not, as COCO keypoints (raw photo px) for 'train --data' and 'compare --photos'.

    Example: [bold]oovpipe label photos/ --calib cal.yaml --out photos/labels.json --split 0.8[/bold]
    """
    import numpy as np

    from oovpipe.io.calibration import load_calibration
    from oovpipe.io.photos import image_files, label_folder, write_coco
    from oovpipe.objects import load_object

    obj = load_object(object)
    camera = load_calibration(calib)
    files = image_files(photos)
    with _progress() as bar:
        task = bar.add_task("label", total=len(files), info="")
        labelled, missed = label_folder(photos, camera, obj, lambda i: bar.update(task, completed=i))
    write_coco(labelled, camera, obj, out)
    res = np.array([p.residual_px for p in labelled])
    typer.echo(f"labelled {len(labelled)} of {len(files)} photos (corner residual mean {res.mean():.3f} px, max "
               f"{res.max():.3f}); wrote {out}")
    for m in missed:
        typer.echo(f"  target not found: {m}")
    if split is not None:
        perm = np.random.default_rng(seed).permutation(len(labelled))
        k = int(round(split * len(labelled)))
        for suffix, idx in (("train", perm[:k]), ("test", perm[k:])):
            part = out.with_name(f"{out.stem}-{suffix}.json")
            write_coco([labelled[i] for i in sorted(idx)], camera, obj, part)
            typer.echo(f"wrote {part}: {len(idx)} photos ({', '.join(labelled[i].path.name for i in sorted(idx))})")


@app.command("evaluate-heatmaps")
def evaluate_heatmaps(
    model: Annotated[str, typer.Argument(help="Model name (s0.5, hourglass_s0.5) or .onnx path.")],
    object: Annotated[str | None, typer.Option(help="Object (built-in or TOML file) [default: the recording's, else chair].")] = None,
    views: Annotated[int, typer.Option(min=7, help="Test views (test background pool), stratified by visibility.")] = 500,
    seed: Annotated[int, typer.Option(help="Seed of the test views.")] = 0,
    threads: Annotated[int, typer.Option(help="ONNX Runtime threads.")] = 2,
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write the table as JSON.")] = None,
    recording: Annotated[Path | None, typer.Option(
        help="Evaluate on the frames of this MCAP recording (with ground truth) instead of test views.")] = None,
    photos: Annotated[Path | None, typer.Option(help="Evaluate on views cut from labelled photos (a target's folder or "
                                                     "a COCO JSON), as 'compare --photos' makes them.")] = None,
    calib: Annotated[Path | None, typer.Option(help="With --photos: the calibration of their camera.")] = None,
) -> None:
    """Keypoint accuracy of a model: PCK@0.05 / @0.1 of N per visibility bin, for points inside
    ("in") and outside ("out", on the canvas) the input image, and the mean peak value of correct
    vs wrong detections. With
    --recording, on the frames a tracker sees, plus the mean peak of maps whose point is off the
    canvas (their label is an empty map), and "opt@gt": the share of frames where minimising the
    heatmap cost from the true pose stays within 5 deg / 5% (low: the network loses those frames;
    high but badly tracked: the tracker does).

    Example: [bold]oovpipe evaluate-heatmaps s0.5 --views 500[/bold];
    [bold]oovpipe evaluate-heatmaps s0.5 --object chessboard --photos DIR --calib CAL.yaml --views 350[/bold]
    """
    import json

    from rich.console import Console
    from rich.table import Table

    from oovpipe.evaluate.heatmap_accuracy import evaluate_heatmaps as run_eval
    from oovpipe.evaluate.heatmap_accuracy import evaluate_recording
    from oovpipe.heatmaps.onnx import OnnxHeatmapper
    from oovpipe.models import resolve_model
    from oovpipe.objects import load_object

    cols = ["in_pck05", "in_pck10", "out_pck05", "out_pck10", "peak_correct", "peak_wrong"]
    heads = ["vis", "views", "in@.05", "in@.1", "out@.05", "out@.1", "peak ok", "peak bad"]
    if recording is not None:
        from oovpipe.io.mcap_source import McapSource

        src = McapSource(recording)
        obj = load_object(object or src.object_name or "chair")
        m = OnnxHeatmapper(resolve_model(model, obj.name), threads=threads)
        if src.object_name and src.object_name != m.object_name:
            raise UserError(f"{m.path}: a model of {m.object_name!r}, but {recording} shows {src.object_name!r}; "
                            f"pick a {src.object_name} model")
        m.check_object(obj, f"--object {object or obj.name}")
        with _progress() as prog:
            task = prog.add_task(f"heatmaps {recording.name}", total=len(src), info="")
            res = evaluate_recording(m, src, progress=lambda i: prog.update(task, completed=i), obj=obj)
        title = f"{m.path.name} on {recording.name}: s = {m.s}, {res['views']} frames, {res['ms_per_view']:.1f} ms/frame"
        cols, heads = cols + ["off_peak", "gt_optimum_tracked"], heads + ["off peak", "opt@gt"]
        heads[1] = "frames"
    else:
        obj = load_object(object or "chair")
        m = OnnxHeatmapper(resolve_model(model, obj.name), threads=threads)
        m.check_object(obj, f"--object {object or obj.name}")
        tv, what = None, "test views"
        if photos is not None:
            from oovpipe.evaluate.compare import CompareConfig, photo_views

            cfg = CompareConfig(models=(), object=obj.name, views=views, seed=seed, photos=photos, calib=calib,
                                out=Path("runs") / f"compare-{obj.name}-optimise-photos")
            cfg.out.mkdir(parents=True, exist_ok=True)
            tv, what = photo_views(cfg, obj, m.N)[0], f"views of the photos in {photos}"
        res = run_eval(m, views, seed, obj=obj, tv=tv)
        title = f"{m.path.name}: s = {m.s}, {res['views']} {what}, {res['ms_per_view']:.1f} ms/view"
    t = Table(title=title)
    for c in heads:
        t.add_column(c, justify="right")
    for r in res["rows"]:
        t.add_row(r["bin"], str(r["views"]), *(f"{r[k]:.2f}" for k in cols))
    # piped to a file or a log, rich would squeeze the table into 80 columns and cut the labels
    Console(width=None if sys.stdout.isatty() else 120).print(t)
    if json_out:
        json_out.write_text(json.dumps(res, indent=1))


@app.command()
def compare(
    models: Annotated[list[str], typer.Argument(help="Model names (s1 s0.5 hourglass_s0.5 ...) or .onnx paths.")],
    object: Annotated[str, typer.Option(help="Object.")] = "chair",
    views: Annotated[int, typer.Option(min=7, help="Test views, stratified over visibility 0.3-1.0.")] = 2500,
    seed: Annotated[int, typer.Option(help="Seed of the views (every model sees the same).")] = 0,
    tracker: Annotated[Tracker, typer.Option(help="Pose stage per view.")] = Tracker.optimise,
    out: Annotated[Path | None, typer.Option(help="Output folder [default: runs/compare-<object>-<tracker>].")] = None,
    references: Annotated[bool, typer.Option(help="Add reference rows: oracle_s<s> (perfect maps per s), epnp-gt.")] = True,
    threads: Annotated[int, typer.Option(help="ONNX Runtime threads.")] = 2,
    photos: Annotated[Path | None, typer.Option(help="Views cut from real photos instead of renders: a folder of "
                                                     "photos of a self-labelling target, or a COCO keypoints JSON.")] = None,
    calib: Annotated[Path | None, typer.Option(help="With --photos: the calibration of their camera.")] = None,
    polish: Annotated[bool, typer.Option(help="Also a row per model with each pose polished on the corners of a "
                                              "chessboard target in the view (MODEL+corners).")] = False,
) -> None:
    """The paper's pose-recovery experiment: per visibility bin, median reprojection, translation
    and rotation errors, ADD@10%, 2D@5px, success (5 deg and 5%) and failures, per model;
    results.json and plot.png. With --photos the views are cut from labelled real photos the same way.

    Example: [bold]oovpipe compare s1 s0.5 s0.33 s0.25 hourglass_s0.5 --views 2500[/bold];
    [bold]oovpipe compare s0.5 s1 --object chessboard --photos DIR --calib CAL.yaml --views 350[/bold]
    """
    import time

    from rich.console import Console
    from rich.table import Table

    from oovpipe.evaluate.compare import CompareConfig
    from oovpipe.evaluate.compare import compare as run_compare

    out = out or Path("runs") / f"compare-{object}-{tracker.value}{'-photos' if photos else ''}"
    cfg = CompareConfig(models=tuple(models), object=object, views=views, seed=seed, tracker=tracker.value, out=out,
                        references=references, threads=threads, photos=photos, calib=calib, polish=polish)
    t0 = time.time()
    try:
        with _progress() as bar:
            tasks = {}

            def show(name, done):
                if name not in tasks:
                    tasks[name] = bar.add_task(f"{name}", total=views, info="")
                bar.update(tasks[name], completed=done)

            res = run_compare(cfg, progress=show)
    except KeyboardInterrupt:
        kept = sorted(p.name for p in out.glob("*.npz")) if out.is_dir() else []
        typer.echo(f"stopped; kept in {out}: {', '.join(kept) or 'nothing'} (each one finished; the same command "
                   "goes on from them)")
        raise
    con = Console()
    for key, title, fmt in (("reproj_px", "median reprojection error (px)", "{:.1f}"),
                            ("trans_pct", "median translation error (% of distance)", "{:.1f}"),
                            ("rot_deg", "median rotation error (deg)", "{:.1f}"),
                            ("add10", "ADD accuracy at 10% of the diameter", "{:.2f}"),
                            ("proj5", "2D-projection accuracy at 5 px", "{:.2f}"),
                            ("success", "success rate (rotation < 5 deg and translation < 5%)", "{:.2f}"),
                            ("fail", "failure rate (no pose or rotation error > 30 deg)", "{:.2f}")):
        t = Table(title=title)
        t.add_column("model", no_wrap=True, min_width=max(map(len, res["models"])))
        t.add_column("steps", justify="right")   # the training budget behind the row (all runs)
        for b in res["bins"]:
            t.add_column(b, justify="right")
        for name, m in res["models"].items():
            t.add_row(name, m.get("steps", "-"), *(fmt.format(r[key]) for r in m["rows"]))
        con.print(t)
    t = Table(title="ms per view")
    for c in ("model", "network", "pose stage"):
        t.add_column(c, justify="right")
    for name, m in res["models"].items():
        t.add_row(name, f"{m['ms_per_view_network']:.1f}", f"{m['ms_per_view_stage']:.1f}")
    con.print(t)
    con.print(f"{len(res['models'])} rows x {res['views']} views in {time.time() - t0:.0f} s; wrote {out / 'results.json'} and "
              f"{out / 'plot.png'}")
