"""The commands that make, read and show recordings: synth, zoom, inspect, replay, record, label."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from oovpipe.commands.common import PosesBy, Trajectory, parse_frames, progress, rerun_target
from oovpipe.errors import UserError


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
        with progress() as bar:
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

def zoom(
    source: Annotated[Path, typer.Argument(help="A photo of the object (raw, as the camera took it), or an MCAP "
                                                "recording with poses on /object/pose (then pick --frame).")],
    out: Annotated[Path, typer.Option(help="MCAP file to write.")],
    calib: Annotated[Path | None, typer.Option(help="Calibration of the camera that took the photo (OpenCV or ROS "
                                                    "YAML, ViSP XML) [default for a recording: its own].")] = None,
    frame: Annotated[int, typer.Option(min=0, help="With a recording: the frame to zoom into (from 0).")] = 0,
    object: Annotated[str | None, typer.Option(help="Object (built-in or TOML file) [default: the recording's; "
                                                    "for a photo: chessboard].")] = None,
    labels: Annotated[Path | None, typer.Option(help="COCO keypoints JSON labelling the photo [default: the "
                                                     "object's target labels it by its corners].")] = None,
    towards: Annotated[str | None, typer.Option(help="Zoom towards this keypoint (a name) or x,y (px of the "
                                                     "undistorted source) [default: a random keypoint].")] = None,
    frames: Annotated[int, typer.Option(min=2, help="Number of frames (30 fps).")] = 150,
    seed: Annotated[int, typer.Option(help="Seed of the zoom's target point and turn.")] = 0,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
) -> None:
    """A real-pixel approach recording from one photo or one recording frame with its pose: frames
    zoom in on the object step by step (each a crop turned about the principal point, an exact
    pinhole camera with its own K), with exact ground truth, until about a quarter of it is in view.

    Example: [bold]oovpipe zoom photos/photo06.jpg --calib cal.yaml --out runs/zoom06.mcap[/bold];
    [bold]oovpipe zoom cube.mcap --frame 50 --object cube --out runs/cube-zoom50.mcap[/bold]
    """
    import numpy as np

    from oovpipe.io.calibration import load_calibration
    from oovpipe.io.capture import image_size
    from oovpipe.io.photos import recording_photos
    from oovpipe.labels import label_photo
    from oovpipe.objects import load_object
    from oovpipe.synth.photo_approach import write_zoom_recording

    if out.exists() and not overwrite:
        raise UserError(f"{out} exists; pass --overwrite to replace it")
    if source.suffix.lower() == ".mcap":
        from oovpipe.io.mcap_source import McapSource

        obj = load_object(object or McapSource(source).object_name or "chessboard")
        override = load_calibration(calib) if calib is not None else None
        (ph,), camera = recording_photos(source, obj, [frame], override)
    else:
        if calib is None:
            raise UserError(f"{source}: a photo needs --calib CAL.yaml, the calibration of the camera that took it")
        obj = load_object(object or "chessboard")
        camera = load_calibration(calib, image_size(source))   # the photo's size for a ViSP XML without one
        ph = label_photo(source, camera, obj, labels)
    with progress() as bar:
        task = bar.add_task(f"zoom {out.name}", total=frames, info="")
        vis = write_zoom_recording(ph, camera, obj, out, frames, seed, progress=lambda i: bar.update(task, completed=i + 1),
                                   towards=towards)
    v = np.array(vis)
    typer.echo(f"wrote {out}: {frames} frames, {out.stat().st_size / 1e6:.1f} MB, visible fraction {v.min():.2f}-{v.max():.2f}")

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
    target, path = rerun_target(rrd, spawn, connect, Path("runs") / f"{rec.stem}-replay.rrd")
    if path:
        path.parent.mkdir(parents=True, exist_ok=True)
    from oovpipe.estimate import Diagnostics

    stream = open_recording(target, str(path) if path else None)
    logger = RerunLogger(stream, obj, log_heatmaps=False)
    start, t0, n = None, time.monotonic(), 0
    try:
        with progress() as bar:
            task = bar.add_task("replay", total=len(src), info="")
            for frame in src:
                if realtime:
                    start = frame.timestamp if start is None else start
                    time.sleep(max(0.0, (frame.timestamp - start) / 1e9 - (time.monotonic() - t0)))
                logger.log_frame(frame, None, None, Diagnostics(), None, None, {})
                n += 1
                bar.advance(task)
    except KeyboardInterrupt as e:
        stopped = e
    else:
        stopped = None
    finally:
        logger.close()
        stream.flush()
        stream.disconnect()
    where = f"wrote {path}" if path else "sent"
    typer.echo(f"{where}: {n} of {len(src)} frames" + (" (stopped)" if stopped else "")
               + (f"; open it with: rerun {path}" if path else ""))
    if stopped:
        raise stopped

def record(
    out: Annotated[Path, typer.Option(help="MCAP file to write.")],
    calib: Annotated[Path, typer.Option(help="Calibration: OpenCV or ROS camera_info YAML, or ViSP camera XML "
                                             "(without an image size, --images give it).")],
    camera: Annotated[int | None, typer.Option(help="Camera index (OpenCV).")] = None,
    video: Annotated[Path | None, typer.Option(help="A video file instead of a camera.")] = None,
    images: Annotated[Path | None, typer.Option(help="A folder of images instead of a camera (PNG, JPEG, PGM/PPM "
                                                     "of 8 or 16 bits), in name order.")] = None,
    object: Annotated[str | None, typer.Option(help="Object in view, stored in the metadata.")] = None,
    max_frames: Annotated[int | None, typer.Option(help="Stop after this many frames.")] = None,
    ground_truth: Annotated[bool, typer.Option(help="With an --object whose \\[target] labels itself (chessboard): "
                                                    "write each frame's pose from the target's corners where found.")] = False,
    poses: Annotated[Path | None, typer.Option(help="Reference poses onto /object/pose: one a line, KEY tx ty tz qx qy qz "
                                                    "qw (T_cam_obj, metres, quaternion xyzw); frames without one carry "
                                                    "none.")] = None,
    poses_by: Annotated[PosesBy, typer.Option(help="What KEY is: a frame index (0 = the first frame read) or a stamp "
                                                   "in seconds (TUM; matched within 20 ms, frames named by their "
                                                   "stamp, e.g. 1305031102.175304.png). auto: index when every KEY is "
                                                   "a whole number without a decimal point, stamp otherwise.")] = PosesBy.auto,
) -> None:
    """Record a camera, a video file or an image folder to MCAP (images + calibration).
    The raw images are kept with the calibration's distortion coefficients (plumb_bob or
    rational_polynomial); readers undistort them. Ctrl-C stops and still leaves a valid, finished file.

    Example: [bold]oovpipe record --camera 0 --calib cam.yaml --out runs/desk.mcap --object screen[/bold]

    Example: [bold]oovpipe record --images mbt/cube --calib mbt/cube.xml --poses reference.txt --object cube
    --out runs/cube.mcap[/bold] (PGM frames, ViSP's camera XML, poses by frame index)
    """
    from oovpipe.io.calibration import load_calibration
    from oovpipe.io.capture import image_size
    from oovpipe.io.mcap_sink import RecordingWriter, check_recordable
    from oovpipe.io.poses import read_poses

    cam = load_calibration(calib, image_size(images) if images is not None else None)
    check_recordable(cam, str(calib))
    reference = read_poses(poses, poses_by) if poses is not None else None
    if ground_truth and reference is not None:
        raise typer.BadParameter("give --ground-truth or --poses, not both")
    labeller = None
    if reference is not None:
        def labeller(frame):
            return reference.at(frame.index, frame.timestamp)
    if ground_truth:
        import cv2

        from oovpipe.io.undistort import Undistorter
        from oovpipe.labels import chessboard_pose
        from oovpipe.objects import load_object

        target = load_object(object) if object else None
        if target is None or target.target_corners is None:
            raise UserError(f"--ground-truth needs an --object with a [target] that labels itself (chessboard), "
                            f"not {object!r}")
        und = Undistorter(cam)

        def labeller(frame):
            found = chessboard_pose(cv2.cvtColor(und(frame.image), cv2.COLOR_RGB2GRAY), target, cam.K)
            return None if found is None else found[0]
    frames = _live_frames(camera, video, images, cam, max_frames)
    meta = {"generator": "oovpipe record", "source": str(camera if camera is not None else video or images)}
    if object:
        meta["object"] = object
    n = labelled = 0
    stopped = False
    with RecordingWriter(out, meta) as w, progress() as bar:
        task = bar.add_task(f"record {out.name}", total=max_frames, info="Ctrl-C to stop")
        w.calibration(cam, 0)
        try:
            for f in frames:
                pose = labeller(f) if labeller else None
                if pose is not None:
                    w.pose(pose, f.timestamp)
                    labelled += 1
                w.image(f.image, f.timestamp)
                bar.advance(task)
        except KeyboardInterrupt:   # the way to stop a camera: exit 0 with the file finished
            stopped = True
        n = w.count   # the images in the file, counted where they are written
        if reference is not None and not labelled and not stopped:   # raised here, the file is not kept
            hint = ("frames have stamps when named by them (1305031102.175304.png)" if reference.by == "stamp"
                    else "indices count the frames read from 0")
            raise UserError(f"{poses}: none of its {len(reference.poses)} poses matches one of the {n} frames by "
                            f"{reference.by} ({hint}); check --poses-by and that the file belongs to these frames")
    with_pose = (f", {labelled} with the target's pose" if ground_truth else
                 f", {labelled} with a reference pose (by {reference.by})" if reference is not None else "")
    typer.echo(f"wrote {out}: {n} frames" + with_pose + (" (stopped)" if stopped else ""))

def _frames_dir(out: Path) -> Path:
    return out.with_name(out.stem + "_frames")


def _frames_as_photos(rec: Path, object_name: str | None, frames: str | None, out: Path):
    """The recording's frames with poses as labelled photos, each written as a PNG (whole files
    only: ``io.files.write_png``) for a COCO file to name."""
    from dataclasses import replace

    from oovpipe.io.files import write_png
    from oovpipe.io.mcap_source import McapSource
    from oovpipe.io.photos import recording_photos
    from oovpipe.objects import load_object

    obj = load_object(object_name or McapSource(rec).object_name or _object_needed(rec))
    labelled, camera = recording_photos(rec, obj, parse_frames(frames))
    folder = _frames_dir(out)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for ph in labelled:
        k = int(str(ph.path).rsplit("#", 1)[1])
        png = folder / f"frame_{k:06d}.png"
        write_png(png, ph.image)
        written.append(replace(ph, path=png))
    return written, camera, obj


def _object_needed(rec: Path) -> str:
    raise UserError(f"{rec}: the recording names no object; pass --object NAME|FILE.toml")


def _live_frames(camera, video, images, cam, max_frames):
    from oovpipe.io.capture import folder_frames, video_frames

    given = [x is not None for x in (camera, video, images)]
    if sum(given) != 1:
        raise typer.BadParameter("give exactly one of --camera, --video, --images")
    # raw frames: a recording keeps what the camera saw, with the coefficients beside it
    if images is not None:
        return folder_frames(images, cam, max_frames=max_frames, undistort=False)
    return video_frames(camera if camera is not None else str(video), cam, max_frames, undistort=False)

def label(
    out: Annotated[Path, typer.Option(help="COCO keypoints JSON to write.")],
    photos: Annotated[Path | None, typer.Argument(help="Folder of photos of a self-labelling target (a printed "
                                                       "chessboard); or give --from-poses.")] = None,
    calib: Annotated[Path | None, typer.Option(help="Calibration of the camera that took the photos (OpenCV or ROS "
                                                    "YAML, ViSP XML).")] = None,
    object: Annotated[str | None, typer.Option(help="Object: with a \\[target] for photos (default chessboard); for "
                                                    "--from-poses the recording's.")] = None,
    from_poses: Annotated[Path | None, typer.Option(help="Label a recording's frames by their poses (/object/pose, "
                                                         "e.g. from 'record --poses'): each frame written as a PNG "
                                                         "beside OUT, every keypoint labelled, in view or not.")] = None,
    frames: Annotated[str | None, typer.Option(help="With --from-poses: the frames, e.g. 0-79 or 0-79,100 [default: "
                                                    "every frame with a pose].")] = None,
    split: Annotated[float | None, typer.Option(min=0.0, max=1.0, help="Also write OUT-train.json / OUT-test.json "
                                                                  "with this share of the photos for training.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the split.")] = 0,
) -> None:
    """Label photos of a printed target by its own corners: each photo's pose from its inner corners
    (undistorted, findChessboardCorners, IPPE), then every keypoint of the object projected, in view
    or not, as COCO keypoints (raw photo px) for 'train --data' and 'compare --photos'.

    Examples: [bold]oovpipe label photos/ --calib cal.yaml --out photos/labels.json --split 0.8[/bold];
    [bold]oovpipe label --from-poses cube.mcap --frames 0-79 --out labels/cube-0-79.json[/bold]
    """
    import numpy as np

    from oovpipe.io.calibration import load_calibration
    from oovpipe.io.capture import image_files, image_size
    from oovpipe.io.photos import write_coco
    from oovpipe.labels import label_folder
    from oovpipe.objects import load_object

    if from_poses is not None:
        if photos is not None:
            raise typer.BadParameter("give a folder of photos or --from-poses, not both")
        labelled, camera, obj = _frames_as_photos(from_poses, object, frames, out)
        write_coco(labelled, camera, obj, out)
        typer.echo(f"labelled {len(labelled)} frames of {from_poses} by their poses; wrote {out} and "
                   f"{len(labelled)} PNGs in {_frames_dir(out)}")
        return
    if photos is None or calib is None:
        raise typer.BadParameter("give a folder of photos and --calib, or --from-poses REC.mcap")
    obj = load_object(object or "chessboard")
    camera = load_calibration(calib, image_size(photos))   # the photos' size for a ViSP XML without one
    files = image_files(photos)
    with progress() as bar:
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
