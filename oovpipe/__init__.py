"""oovpipe: camera pose of a known object from close-up views.

The Python API, for a robot's own loop::

    import oovpipe

    with oovpipe.Tracker("chair", sinks=[oovpipe.RerunSink("chair.rrd")]) as tracker:
        for frame in oovpipe.open("recordings/chair.mcap"):
            est = tracker(frame.image, frame.camera)   # est.pose (T_cam_obj), est.score, est.lost

Names are loaded on first use (``import oovpipe`` itself imports nothing heavy).
"""

from __future__ import annotations

from pathlib import Path

_LAZY = {
    "Tracker": ("oovpipe.tracking", "Tracker"),
    "RerunSink": ("oovpipe.io.rerun_log", "RerunSink"),
    "TrackConfig": ("oovpipe.config", "TrackConfig"),
    "resolve_config": ("oovpipe.config", "resolve"),
    "load_object": ("oovpipe.objects", "load_object"),
    "load_calibration": ("oovpipe.io.calibration", "load_calibration"),
    "Camera": ("oovpipe.geometry", "Camera"),
    "Pose": ("oovpipe.geometry", "Pose"),
    "pose_error": ("oovpipe.geometry", "pose_error"),
    "Frame": ("oovpipe.frame", "Frame"),
    "Estimate": ("oovpipe.estimate", "Estimate"),
    "UserError": ("oovpipe.errors", "UserError"),
}

__all__ = [*_LAZY, "open"]

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v")


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'oovpipe' has no attribute {name!r}")


def open(path: str | Path, calib: str | Path | None = None, *, image_topic: str | None = None,
         max_frames: int | None = None, undistort: bool = True):
    """The frames of a recording as ``track`` reads it: an MCAP file (ours, Foxglove or a ROS 2
    bag's ``.mcap``) or a video file (by its suffix) (then ``calib``, a calibration file, is needed). Each ``Frame`` has
    ``image`` [H x W x 3] uint8 RGB, ``camera`` (pinhole once undistorted), ``timestamp`` ns and
    ``gt`` (the recorded pose, or None). ``calib`` overrides an MCAP's own calibration."""
    from oovpipe.errors import UserError
    from oovpipe.io.calibration import load_calibration

    path = Path(path)
    camera = load_calibration(calib) if calib is not None else None
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        from oovpipe.io.mcap_source import McapSource

        return McapSource(path, image_topic=image_topic, camera=camera, max_frames=max_frames, undistort=undistort)
    if camera is None:
        raise UserError(f"{path}: a video needs its calibration: oovpipe.open(path, calib='cam.yaml')")
    from oovpipe.io.capture import video_frames

    return video_frames(str(path), camera, max_frames, undistort=undistort)
