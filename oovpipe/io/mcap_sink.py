"""Writing recordings: Foxglove protobuf schemas in MCAP (docs/design.md, Formats).

The writer always finishes the file (footer, summary) when its ``with`` block ends, also on
Ctrl-C or an error, so a recording cut short is still a valid MCAP file. ``atomic=True`` writes
to a temporary name and renames on success, so a failed run never leaves a half file behind.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from pathlib import Path

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.well_known import MessageEncoding
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose
from oovpipe.io.undistort import model_name

TOPIC_IMAGE = "/camera/image"
TOPIC_CALIBRATION = "/camera/calibration"
TOPIC_GT = "/object/pose"
TOPIC_ESTIMATE = "/oovpipe/estimate"
CAMERA_FRAME = "camera"
METADATA_NAME = "oovpipe"


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def calibration_msg(camera: Camera, ns: int) -> CameraCalibration:
    """The raw camera, coefficients and all: ``distortion_model`` by their count (5 plumb_bob, 8
    rational_polynomial, 4 as plumb_bob with k3 = 0; ``undistort.model_name``, which raises
    ``ValueError`` for 12 or 14). P = [K | 0]: the undistorted image keeps K."""
    K = np.asarray(camera.K, float)
    P = np.hstack([K, np.zeros((3, 1))])
    model, D = model_name(camera.distortion)
    return CameraCalibration(timestamp=_stamp(ns), frame_id=CAMERA_FRAME, width=camera.width,
                             height=camera.height, distortion_model=model,
                             D=D, K=K.ravel().tolist(), R=np.eye(3).ravel().tolist(), P=P.ravel().tolist())


def check_recordable(camera: Camera, where: str) -> None:
    """A ``UserError`` naming ``where`` when ``camera``'s coefficients have no name in the
    recording's format (12 or 14: OpenCV's thin-prism and tilted models)."""
    try:
        model_name(camera.distortion)
    except ValueError as e:
        raise UserError(f"{where}: {e}") from None


def pose_msg(pose: Pose, ns: int) -> PoseInFrame:
    """The object's pose in the camera frame (T_cam_obj)."""
    msg = PoseInFrame(timestamp=_stamp(ns), frame_id=CAMERA_FRAME)
    x, y, z, w = pose.quat()  # Foxglove quaternions are x, y, z, w like ours
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, pose.t)
    msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = x, y, z, w
    return msg


@contextlib.contextmanager
def _signals_held():
    """A SIGINT or SIGTERM during the block takes effect after it (in the main thread; elsewhere a
    no-op). Masking the signal would not do: the kernel may hand it to another thread, and Python
    raises it in the main thread all the same, so the handlers are swapped for a recorder."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = {sig: signal.signal(sig, lambda n, _frame: got.append(n)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if got:
            handler = old[got[0]]
            if callable(handler):
                handler(got[0], None)          # e.g. KeyboardInterrupt, or the CLI's SIGTERM one
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), got[0])


class RecordingWriter:
    """``with RecordingWriter(path, metadata) as w: w.calibration(cam, t); w.image(rgb, t); ...``"""

    def __init__(self, path: str | Path, metadata: dict | None = None, image_format: str = "jpeg",
                 jpeg_quality: int = 90, atomic: bool = True, chunk_size: int = 128 * 1024):
        self.path = Path(path)
        self.metadata = metadata or {}
        self.image_format = image_format
        self.jpeg_quality = jpeg_quality
        self.atomic = atomic
        self.chunk_size = chunk_size  # small chunks: a file cut short loses at most one chunk
        self._channels: dict[str, int] = {}
        self.count = 0
        self._lock = threading.Lock()

    def __enter__(self) -> RecordingWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._target = self.path.with_name(self.path.name + ".part") if self.atomic else self.path
        self._file = open(self._target, "wb")
        self._writer = Writer(self._file, chunk_size=self.chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="oovpipe")
        if self.metadata:
            self._writer.add_metadata(METADATA_NAME, {k: str(v) if not isinstance(v, str) else v
                                                     for k, v in self.metadata.items()})
        return self

    def add_metadata(self, name: str, values: dict) -> None:
        """A metadata record ``name`` of string values, e.g. a run's settings and summary as JSON."""
        with self._lock:
            self._writer.add_metadata(name, {k: v if isinstance(v, str) else str(v) for k, v in values.items()})

    def __exit__(self, exc_type, exc, tb) -> None:
        self._writer.finish()
        self._file.close()
        if self.atomic:
            if exc_type is None or issubclass(exc_type, KeyboardInterrupt):
                os.replace(self._target, self.path)
            else:
                self._target.unlink(missing_ok=True)

    def _write(self, topic: str, msg, ns: int) -> None:
        with self._lock:   # the recording tap and the estimate sink may write from two threads
            self._write_locked(topic, msg, ns)

    def _write_locked(self, topic: str, msg, ns: int) -> None:
        if topic not in self._channels:
            schema_id = register_schema(self._writer, type(msg))
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.Protobuf, schema_id=schema_id)
        self._writer.add_message(self._channels[topic], log_time=ns, data=msg.SerializeToString(),
                                 publish_time=ns)

    def calibration(self, camera: Camera, ns: int) -> None:
        self._write(TOPIC_CALIBRATION, calibration_msg(camera, ns), ns)

    def image(self, rgb: np.ndarray, ns: int) -> None:
        ext = ".png" if self.image_format == "png" else ".jpg"
        params = [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality] if ext == ".jpg" else []
        ok, buf = cv2.imencode(ext, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params)
        if not ok:
            raise RuntimeError("image encoding failed")
        msg = CompressedImage(timestamp=_stamp(ns), frame_id=CAMERA_FRAME, data=buf.tobytes(), format=self.image_format)
        with _signals_held():   # written and counted together: a Ctrl-C between the two would miscount
            self._write(TOPIC_IMAGE, msg, ns)
            self.count += 1

    def pose(self, pose: Pose, ns: int, topic: str = TOPIC_GT) -> None:
        self._write(topic, pose_msg(pose, ns), ns)


class EstimateSink:
    """A sink: each frame's pose estimate to ``TOPIC_ESTIMATE`` of an open ``RecordingWriter``."""

    name = "write"

    def __init__(self, writer: RecordingWriter):
        self.writer = writer

    def __call__(self, frame, heat, est) -> None:
        if est.pose is not None:
            self.writer.pose(est.pose, frame.timestamp, topic=TOPIC_ESTIMATE)
