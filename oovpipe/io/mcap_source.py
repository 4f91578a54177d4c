"""Reading recordings: our Foxglove-protobuf MCAP files and ROS 2 bags in MCAP.

``McapSource(path)`` scans the file once (schemas, channels, metadata, calibration, ground
truth, image count; no image is decoded), then iterating it yields ``Frame``s. Both passes
stream records, so a truncated file yields the frames before the break and one warning.
"""

from __future__ import annotations

import bisect
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from oovpipe.errors import UserError
from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose
from oovpipe.io.mcap_sink import METADATA_NAME
from oovpipe.io.undistort import FisheyeModel, check_distortion, pinhole, undistort_frames

log = logging.getLogger(__name__)

MAGIC = b"\x89MCAP0\r\n"
IMAGE_SCHEMAS = ("foxglove.CompressedImage", "foxglove.RawImage",
                 "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")
CALIBRATION_SCHEMAS = ("foxglove.CameraCalibration", "sensor_msgs/msg/CameraInfo")
POSE_SCHEMAS = ("foxglove.PoseInFrame", "geometry_msgs/msg/PoseStamped")
GT_TOPICS = ("/object/pose",)
GT_MAX_DT_NS = 20_000_000  # a ground-truth pose further than 20 ms from the image is not used


@dataclass
class TopicInfo:
    topic: str
    schema: str
    encoding: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class _Scan:
    topics: dict[int, TopicInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    calibrations: list[tuple[int, Camera]] = field(default_factory=list)
    poses: dict[str, list[tuple[int, Pose]]] = field(default_factory=dict)
    truncated: str | None = None


def _decoders():
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
    from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

    return [ProtobufDecoders(), Ros2Decoders()]


def _camera_from(schema: str, msg) -> Camera:
    """The raw camera of a calibration message. ``distortion_model`` and the coefficients are
    checked (``check_distortion``): a fisheye model or a count OpenCV does not take raises
    ``ValueError``; the count decides the model (recordings of oovpipe before 0.2 named 8
    coefficients plumb_bob)."""
    if schema == "foxglove.CameraCalibration":
        K, D, w, h = msg.K, msg.D, msg.width, msg.height
    else:  # sensor_msgs/msg/CameraInfo
        K, D, w, h = msg.k, msg.d, msg.width, msg.height
    K = np.asarray(K, float).reshape(3, 3)
    if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError("calibration has no valid focal length")
    if w <= 0 or h <= 0:
        raise ValueError(f"calibration image size {w}x{h} is not positive")
    return Camera(K, int(w), int(h), check_distortion(list(D), msg.distortion_model))


def _pose_from(schema: str, msg) -> Pose:
    p, q = msg.pose.position, msg.pose.orientation
    quat = np.array([q.x, q.y, q.z, q.w], float)
    if not np.isfinite(quat).all() or np.linalg.norm(quat) < 1e-6:
        raise ValueError("pose has an invalid quaternion")
    return Pose.from_quat(quat / np.linalg.norm(quat), np.array([p.x, p.y, p.z], float))


def _image_from(schema: str, msg) -> np.ndarray:
    """Decode to [H x W x 3] uint8 RGB."""
    if schema in ("foxglove.CompressedImage", "sensor_msgs/msg/CompressedImage"):
        bgr = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"cannot decode {msg.format!r} image data")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    enc = msg.encoding.lower()
    channels = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "bgra8": 4}.get(enc)
    if channels is None:
        raise ValueError(f"unsupported raw image encoding {msg.encoding!r}")
    data = np.frombuffer(bytes(msg.data), np.uint8)
    if data.size < msg.step * msg.height:
        raise ValueError("raw image data is shorter than step x height")
    img = data[: msg.step * msg.height].reshape(msg.height, msg.step)[:, : msg.width * channels]
    img = img.reshape(msg.height, msg.width, channels)
    if enc == "mono8":
        return np.repeat(img, 3, axis=2)
    if enc.startswith("bgr"):
        return np.ascontiguousarray(img[..., 2::-1])
    return np.ascontiguousarray(img[..., :3])


def check_mcap(path: Path) -> None:
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        raise UserError(f"{path}: not an MCAP file (bad magic bytes); give a .mcap recording")


def _records(path: Path, scan: _Scan | None):
    """Stream records; on a break, note it in ``scan`` (first pass) and stop."""
    with open(path, "rb") as f:
        try:
            yield from StreamReader(f, skip_magic=False).records
        except (McapError, EOFError, ValueError, OSError) as e:
            if scan is not None:
                scan.truncated = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        except Exception as e:  # zstd/lz4 errors from a cut chunk have library-specific types
            if scan is not None:
                scan.truncated = type(e).__name__


class McapSource:
    """Frames from an MCAP recording.

    :param path: the .mcap file.
    :param image_topic: the image topic; default: the only (or first) topic with an image schema.
    :param camera: calibration to use instead of the recording's.
    :param max_frames: stop after this many frames.
    :param undistort: yield undistorted images with a pinhole camera (``undistort_frames``; the
        default: what every stage expects); False: the raw images with the recorded calibration.
    """

    def __init__(self, path: str | Path, image_topic: str | None = None, camera: Camera | None = None,
                 max_frames: int | None = None, undistort: bool = True):
        self.path = Path(path)
        self.undistort = undistort
        check_mcap(self.path)
        self._decoders = _decoders()
        self._scan = self._first_pass()
        if self._scan.truncated:
            log.warning("%s: file is truncated or damaged (%s); using the frames before the break",
                        self.path, self._scan.truncated)
        images = [t for t in self._scan.topics.values() if t.schema in IMAGE_SCHEMAS and t.count]
        if image_topic is not None:
            match = [t for t in images if t.topic == image_topic]
            if not match:
                raise UserError(f"{self.path}: no image topic {image_topic!r}; image topics here: "
                                f"{', '.join(t.topic for t in images) or 'none'}")
            self.image_info = match[0]
        elif not images:
            raise UserError(f"{self.path}: no image messages (topics: "
                            f"{', '.join(sorted(t.topic for t in self._scan.topics.values())) or 'none'}); "
                            "record images on /camera/image")
        else:
            self.image_info = sorted(images, key=lambda t: t.topic)[0]
        self.camera_override = camera
        if camera is None and not self._scan.calibrations:
            raise UserError(f"{self.path}: no camera calibration in the recording; "
                            "pass --calib CAL.yaml (OpenCV or ROS camera_info YAML)")
        self.max_frames = max_frames
        gt = self._scan.poses.get(GT_TOPICS[0]) or next(
            (v for k, v in self._scan.poses.items() if "estimate" not in k), [])
        gt.sort(key=lambda p: p[0])
        self._gt_times = [t for t, _ in gt]
        self._gt = [p for _, p in gt]

    # ---- what the recording says about itself ----
    @property
    def metadata(self) -> dict[str, str]:
        return dict(self._scan.metadata.get(METADATA_NAME, {}))

    @property
    def object_name(self) -> str | None:
        return self.metadata.get("object")

    @property
    def topics(self) -> list[TopicInfo]:
        return sorted(self._scan.topics.values(), key=lambda t: t.topic)

    @property
    def calibration(self) -> Camera:
        """The raw camera (with its distortion): ``--calib``'s, else the recording's first."""
        return self.camera_override or self._scan.calibrations[0][1]

    @property
    def camera(self) -> Camera:
        """The camera of the frames this source yields: pinhole when it undistorts."""
        return pinhole(self.calibration) if self.undistort else self.calibration

    @property
    def truncated(self) -> bool:
        return self._scan.truncated is not None

    @property
    def has_ground_truth(self) -> bool:
        return bool(self._gt)

    def __len__(self) -> int:
        n = self.image_info.count
        return n if self.max_frames is None else min(n, self.max_frames)

    def _first_pass(self) -> _Scan:
        scan = _Scan()
        schemas: dict[int, Schema] = {}
        decode: dict[int, object] = {}
        for rec in _records(self.path, scan):
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel) and rec.id not in scan.topics:  # the summary repeats channels
                schema = schemas.get(rec.schema_id)
                name = schema.name if schema else ""
                scan.topics[rec.id] = TopicInfo(rec.topic, name, rec.message_encoding)
                if name in CALIBRATION_SCHEMAS or name in POSE_SCHEMAS:
                    decode[rec.id] = self._decoder(rec, schema)
            elif isinstance(rec, Metadata):
                scan.metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Message) and rec.channel_id in scan.topics:
                info = scan.topics[rec.channel_id]
                info.count += 1
                info.first_ns = rec.log_time if info.first_ns is None else min(info.first_ns, rec.log_time)
                info.last_ns = rec.log_time if info.last_ns is None else max(info.last_ns, rec.log_time)
                if rec.channel_id in decode and decode[rec.channel_id] is not None:
                    try:
                        msg = decode[rec.channel_id](rec.data)
                        if info.schema in CALIBRATION_SCHEMAS:
                            scan.calibrations.append((rec.log_time, _camera_from(info.schema, msg)))
                        else:
                            scan.poses.setdefault(info.topic, []).append((rec.log_time, _pose_from(info.schema, msg)))
                    except FisheyeModel as e:
                        raise UserError(f"{self.path}: the calibration on {info.topic}: {e}") from None
                    except Exception as e:
                        raise UserError(f"{self.path}: corrupt {info.schema} message on {info.topic} at "
                                        f"{rec.log_time} ns ({e}); re-record or drop that topic") from None
        return scan

    def _decoder(self, channel: Channel, schema: Schema | None):
        for factory in self._decoders:
            try:
                dec = factory.decoder_for(channel.message_encoding, schema)
            except Exception as e:  # a damaged schema record: protobuf and ROS 2 raise their own kinds
                raise UserError(f"{self.path}: corrupt schema {schema.name if schema else ''!r} of {channel.topic} "
                                f"({type(e).__name__}); re-record the file") from None
            if dec is not None:
                return dec
        return None

    def _calibration_at(self, ns: int) -> Camera | None:
        if self.camera_override is not None:
            return self.camera_override
        best = None
        for t, cam in self._scan.calibrations:
            if t <= ns or best is None:
                best = cam
        return best

    def _gt_at(self, ns: int) -> Pose | None:
        if not self._gt_times:
            return None
        i = bisect.bisect_left(self._gt_times, ns)
        near = [j for j in (i - 1, i) if 0 <= j < len(self._gt_times)]
        j = min(near, key=lambda j: abs(self._gt_times[j] - ns))
        return self._gt[j] if abs(self._gt_times[j] - ns) <= GT_MAX_DT_NS else None

    def __iter__(self) -> Iterator[Frame]:
        return undistort_frames(self._raw_frames()) if self.undistort else self._raw_frames()

    def _raw_frames(self) -> Iterator[Frame]:
        schemas: dict[int, Schema] = {}
        image_channel, decoder = None, None
        index = 0
        for rec in _records(self.path, None):
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel) and rec.topic == self.image_info.topic and image_channel is None:
                image_channel, decoder = rec.id, self._decoder(rec, schemas.get(rec.schema_id))
                if decoder is None:
                    raise UserError(f"{self.path}: no decoder for {rec.topic} "
                                    f"({rec.message_encoding}); use protobuf or ROS 2 CDR")
            elif isinstance(rec, Message) and rec.channel_id == image_channel:
                if self.max_frames is not None and index >= self.max_frames:
                    return
                try:
                    msg = decoder(rec.data)
                    image = _image_from(self.image_info.schema, msg)
                except Exception as e:
                    raise UserError(f"{self.path}: corrupt image message #{index} on {self.image_info.topic} "
                                    f"at {rec.log_time} ns ({e}); re-record the file") from None
                cam = self._calibration_at(rec.log_time)
                if (image.shape[1], image.shape[0]) != (cam.width, cam.height):
                    raise UserError(f"{self.path}: image #{index} is {image.shape[1]}x{image.shape[0]} but the "
                                    f"calibration is {cam.width}x{cam.height}; pass a matching --calib")
                jpeg = bytes(msg.data) if str(getattr(msg, "format", "")).lower() in ("jpeg", "jpg") else None
                yield Frame(index, rec.log_time, image, cam, self._gt_at(rec.log_time), jpeg)
                index += 1
