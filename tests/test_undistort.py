"""Lens distortion: a view seen through a known lens, recorded raw with its coefficients, reads back
undistorted and gives the pinhole view's pose; the coefficients survive the MCAP round trip under
the right ``distortion_model``."""

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, pose_error, project
from oovpipe.io.mcap_sink import RecordingWriter, check_recordable
from oovpipe.io.mcap_source import McapSource
from oovpipe.io.undistort import Undistorter, distort_points, undistort_points
from oovpipe.objects import load_object
from oovpipe.pose.solvers import solve_pnp
from oovpipe.synth.render import RenderConfig, render

W, H = 320, 240
K = np.array([[230.0, 0, 161.3], [0, 230.0, 118.6], [0, 0, 1]])
# OpenCV's rational model, a barrel lens: the corners of the frame move by ~31 px
D8 = np.array([-0.06, 0.01, 0.0012, -0.0008, -0.002, 0.1, -0.01, 0.005])
MARGIN = 60  # the pinhole render is this much larger on each side: a barrel lens sees more

TARGET = """
name = "dots"
[keypoints]
names = ["d00", "d01", "d02", "d10", "d11", "d12", "d20", "d21", "d22"]
points = [[-0.12, -0.08, 0.011], [0.0, -0.08, 0.011], [0.12, -0.08, 0.011],
          [-0.12, 0.0, 0.011], [0.0, 0.0, 0.011], [0.12, 0.0, 0.011],
          [-0.12, 0.08, 0.011], [0.0, 0.08, 0.011], [0.12, 0.08, 0.011]]
[[parts]]
name = "board"
center = [0.0, 0.0, 0.005]
size = [0.32, 0.22, 0.01]
color = [40, 40, 40]
"""


def _dots_object(tmp_path):
    """A dark board with a white 16 mm square around each of its 9 keypoints."""
    text = TARGET
    for x in (-0.12, 0.0, 0.12):
        for y in (-0.08, 0.0, 0.08):
            text += f"[[parts]]\nname = \"dot\"\ncenter = [{x}, {y}, 0.0105]\nsize = [0.016, 0.016, 0.001]\ncolor = [255, 255, 255]\n"
    p = tmp_path / "dots.toml"
    p.write_text(text)
    return load_object(p)


def _dots(image: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """Centroids of the white squares [n x 2], each the blob nearest its expected place."""
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    n, labels, stats, cents = cv2.connectedComponentsWithStats((gray > 128).astype(np.uint8))
    out = []
    for e in expected:
        j = 1 + np.argmin(np.linalg.norm(cents[1:] - e, axis=1))
        ys, xs = np.nonzero(labels == j)
        w = gray[ys, xs] - 128   # intensity-weighted: the anti-aliased edge counts by its share
        out.append([np.sum(w * xs) / w.sum(), np.sum(w * ys) / w.sum()])
    return np.array(out)


def _through_the_lens(big: np.ndarray, raw_camera: Camera) -> np.ndarray:
    """The raw image a lens with ``raw_camera``'s coefficients takes of the scene of ``big`` (a
    pinhole render with K shifted by MARGIN): each raw pixel reads the pinhole image where its
    ray goes."""
    grid = np.stack(np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64)), -1).reshape(-1, 2)
    src = (undistort_points(raw_camera, grid) + MARGIN).reshape(H, W, 2).astype(np.float32)
    return cv2.remap(big, src[..., 0], src[..., 1], cv2.INTER_LINEAR)


def test_pose_through_a_distorted_lens_equals_the_pinhole_one(tmp_path):
    obj = _dots_object(tmp_path)
    gt = Pose.look_at(np.array([-0.1, -0.19, 0.11]), np.array([0.006, -0.009, 0.0]))  # oblique, filling the frame
    pin = Camera(K, W, H)
    raw_cam = Camera(K, W, H, D8)
    Kbig = K.copy()
    Kbig[:2, 2] += MARGIN
    cfg = RenderConfig(tint=0.0, noise_std=(0.0, 0.0), blur_prob=0.0, ambient=(0.9, 0.9), diffuse=(0.1, 0.1))
    black = np.zeros((H + 2 * MARGIN, W + 2 * MARGIN, 3), np.uint8)
    big = render(obj, Camera(Kbig, W + 2 * MARGIN, H + 2 * MARGIN), gt, np.random.default_rng(0), cfg, black).image
    pinhole_view = big[MARGIN:MARGIN + H, MARGIN:MARGIN + W]
    raw = _through_the_lens(big, raw_cam)
    truth = project(pin, gt, obj.keypoints)
    assert np.linalg.norm(distort_points(raw_cam, truth) - truth, axis=1).max() > 8  # the lens matters here

    rec = tmp_path / "lens.mcap"
    with RecordingWriter(rec, {"object": "dots"}, image_format="png") as w:
        w.calibration(raw_cam, 0)
        w.image(raw, 1)
        w.pose(gt, 1)
    frame = next(iter(McapSource(rec)))
    assert frame.camera.distortion is None and np.allclose(frame.camera.K, K)
    assert (frame.camera.width, frame.camera.height) == (W, H)
    # the undistorted frame is the pinhole render (two bilinear resamplings apart)
    diff = np.abs(frame.image.astype(int) - pinhole_view.astype(int))
    assert np.median(diff) <= 1 and np.mean(diff) < 4, (np.median(diff), np.mean(diff))

    def pose_from(image, cam):
        return solve_pnp(obj.keypoints, _dots(image, truth), cam.K)

    reference = pose_from(pinhole_view, pin)
    from_lens = pose_from(frame.image, frame.camera)
    e = pose_error(from_lens, reference, pin, obj.keypoints)
    assert e.rot_deg < 0.25 and e.trans_pct < 0.5 and e.reproj_px < 0.3, e
    assert pose_error(reference, gt, pin, obj.keypoints).rot_deg < 0.5
    # the raw frame read as if it were pinhole (the old behaviour) is far off
    ignored = pose_from(next(iter(McapSource(rec, undistort=False))).image, pin)
    e_ignored = pose_error(ignored, reference, pin, obj.keypoints)   # measured: 4.9 px, 4.8% against 0.1 px, 0.01%
    assert e_ignored.reproj_px > 10 * e.reproj_px + 1 and e_ignored.trans_pct > 2, e_ignored


def test_points_and_images_undistort_consistently():
    cam = Camera(K, W, H, D8)
    pts = np.array([[5.0, 7.0], [160.0, 120.0], [310.0, 230.0], [20.0, 200.0]])
    assert np.allclose(distort_points(cam, undistort_points(cam, pts)), pts, atol=1e-4)
    u = Undistorter(cam)
    assert u.camera.distortion is None and np.array_equal(u.camera.K, cam.K)
    img = np.zeros((H, W), np.uint8)
    cv2.circle(img, (300, 220), 3, 255, -1)
    ys, xs = np.nonzero(u(img) > 127)
    assert np.allclose([xs.mean(), ys.mean()], u.points(np.array([[300.0, 220.0]]))[0], atol=0.5)
    assert Undistorter(Camera(K, W, H)).__call__(img) is img   # a pinhole camera: nothing to do
    with pytest.raises(ValueError, match="calibration is 320x240"):
        u(np.zeros((10, 10), np.uint8))


def _recorded_calibration(path):
    with open(path, "rb") as f:
        for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if channel.topic == "/camera/calibration":
                return msg
    return None


@pytest.mark.parametrize("D,model,written", [
    (D8, "rational_polynomial", D8),
    (D8[:5], "plumb_bob", D8[:5]),
    (D8[:4], "plumb_bob", np.r_[D8[:4], 0.0]),   # OpenCV's 4: plumb_bob with k3 = 0, not fisheye
    (None, "", np.zeros(0)),
])
def test_recording_names_the_distortion_model_by_count(tmp_path, D, model, written):
    rec = tmp_path / "cal.mcap"
    with RecordingWriter(rec) as w:
        w.calibration(Camera(K, W, H, D), 0)
        w.image(np.zeros((H, W, 3), np.uint8), 1)
    msg = _recorded_calibration(rec)
    assert msg.distortion_model == model and np.allclose(list(msg.D), written)
    back = McapSource(rec).calibration.distortion
    assert (back is None) if D is None else np.allclose(back, written)


def test_twelve_coefficients_have_no_name_to_record():
    with pytest.raises(UserError, match="cal.yaml: 12 distortion coefficients .* no distortion_model name"):
        check_recordable(Camera(K, W, H, np.r_[D8, 0.001, 0, 0, 0]), "cal.yaml")


def test_record_images_keeps_raw_frames_and_rational_coefficients(tmp_path):
    """``record --images`` with an 8-coefficient OpenCV calibration: the recording holds the raw
    photo and rational_polynomial with the 8 numbers, ``inspect`` shows them, reading undistorts."""
    from typer.testing import CliRunner

    from oovpipe.cli import app
    from oovpipe.io.calibration import save_calibration

    d = tmp_path / "photos"
    d.mkdir()
    img = np.zeros((H, W, 3), np.uint8)
    img[::16] = 255
    cv2.imwrite(str(d / "a.png"), img)
    cal = tmp_path / "cal.yaml"
    save_calibration(Camera(K, W, H, D8), cal)
    out = tmp_path / "p.mcap"
    runner = CliRunner()
    r = runner.invoke(app, ["record", "--images", str(d), "--calib", str(cal), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert _recorded_calibration(out).distortion_model == "rational_polynomial"
    r = runner.invoke(app, ["inspect", str(out)])
    assert r.exit_code == 0 and "rational_polynomial [-0.06, 0.01, 0.0012, -0.0008, -0.002, 0.1, -0.01, 0.005]" in r.output
    raw = next(iter(McapSource(out, undistort=False))).image
    assert np.abs(raw.astype(int) - img).mean() < 3   # jpeg 90 of the raw photo, not undistorted
    und = next(iter(McapSource(out))).image
    assert np.abs(und.astype(int) - Undistorter(Camera(K, W, H, D8))(raw)).max() == 0


def test_ros2_camera_info_models(tmp_path):
    """A ROS 2 bag (written by rosbags) with rational_polynomial CameraInfo reads its 8
    coefficients and undistorts; an equidistant (fisheye) one is refused in one line."""
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    pattern = np.zeros((H, W), np.uint8)
    pattern[:, ::20] = pattern[::20] = 255

    def bag(name, model, d):
        path = tmp_path / name
        with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
            ci = w.add_connection("/cam/info", "sensor_msgs/msg/CameraInfo", typestore=ts)
            im = w.add_connection("/cam/image_raw", "sensor_msgs/msg/Image", typestore=ts)
            hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="cam")
            info = T["sensor_msgs/msg/CameraInfo"](
                header=hdr, height=H, width=W, distortion_model=model, d=np.asarray(d, float), k=K.ravel(),
                r=np.eye(3).ravel(), p=np.zeros(12), binning_x=0, binning_y=0,
                roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
            w.write(ci, 10**9, ts.serialize_cdr(info, "sensor_msgs/msg/CameraInfo"))
            img = T["sensor_msgs/msg/Image"](header=hdr, height=H, width=W, encoding="mono8", is_bigendian=0, step=W,
                                             data=pattern.ravel())
            w.write(im, 10**9, ts.serialize_cdr(img, "sensor_msgs/msg/Image"))
        return next(path.glob("*.mcap"))

    src = McapSource(bag("rational", "rational_polynomial", D8))
    assert np.allclose(src.calibration.distortion, D8)
    frame = next(iter(src))
    assert frame.camera.distortion is None
    assert np.array_equal(frame.image[..., 0], Undistorter(Camera(K, W, H, D8))(pattern))
    fisheye = bag("fisheye", "equidistant", [0.1, 0.01, 0.0, 0.0])
    with pytest.raises(UserError, match="equidistant.* fisheye"):
        McapSource(fisheye)
