import subprocess
import sys

import numpy as np
import pytest
from conftest import about

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose
from oovpipe.io.calibration import load_calibration, save_calibration
from oovpipe.io.mcap_sink import RecordingWriter
from oovpipe.io.mcap_source import McapSource


def test_read_our_recording(tiny_rec):
    src = McapSource(tiny_rec)
    assert src.object_name == "chair" and len(src) == 12 and src.has_ground_truth
    frames = list(src)
    assert len(frames) == 12
    assert frames[0].image.shape == (120, 160, 3)
    assert all(f.gt is not None for f in frames)
    assert frames[1].timestamp - frames[0].timestamp == 1_000_000_000 // 30
    assert np.isclose(src.camera.K[0, 2], 79.5)


def test_max_frames(tiny_rec):
    assert len(list(McapSource(tiny_rec, max_frames=5))) == 5


def test_truncated_file_yields_frames_before_break(tmp_path, caplog):
    from conftest import ROOT

    data = (ROOT / "recordings" / "chair.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with caplog.at_level("WARNING"):
        src = McapSource(cut)
        frames = list(src)
    assert src.truncated
    assert 100 < len(frames) < 300
    assert sum("truncated" in r.message for r in caplog.records) == 1


def test_not_mcap(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"GIF89a not an mcap at all")
    with pytest.raises(UserError, match=about(p, "not an MCAP file")):
        McapSource(p)


def _write(path, *, calib=True, image=True, corrupt=False):
    cam = Camera.from_fov(64, 48)
    with RecordingWriter(path, {"object": "chair"}) as w:
        if calib:
            w.calibration(cam, 1)
        if image:
            if corrupt:
                from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

                w._write("/camera/image", CompressedImage(data=b"\xff\xd8garbage", format="jpeg"), 2)
            else:
                w.image(np.zeros((48, 64, 3), np.uint8), 2)
        w.pose(Pose.identity(), 2)


def test_mcap_without_images(tmp_path):
    p = tmp_path / "noimg.mcap"
    _write(p, image=False)
    with pytest.raises(UserError, match=about(p, "no image messages")):
        McapSource(p)


def test_missing_calibration(tmp_path):
    p = tmp_path / "nocal.mcap"
    _write(p, calib=False)
    with pytest.raises(UserError, match=about(p, "no camera calibration")):
        McapSource(p)
    # a calibration file fixes it
    assert len(list(McapSource(p, camera=Camera.from_fov(64, 48)))) == 1


def test_corrupt_image(tmp_path):
    p = tmp_path / "corrupt.mcap"
    _write(p, corrupt=True)
    with pytest.raises(UserError, match=about(p, "corrupt image message")):
        list(McapSource(p))


def test_failed_write_leaves_no_file(tmp_path):
    p = tmp_path / "fail.mcap"
    with pytest.raises(RuntimeError):
        with RecordingWriter(p) as w:
            w.calibration(Camera.from_fov(64, 48), 0)
            raise RuntimeError("boom")
    assert not p.exists() and not list(tmp_path.iterdir())


def test_calibration_files(tmp_path):
    cam = Camera.from_fov(640, 480, 70)
    p = tmp_path / "cv.yaml"
    save_calibration(cam, p)
    back = load_calibration(p)
    assert np.allclose(back.K, cam.K) and (back.width, back.height) == (640, 480)
    ros = tmp_path / "ros.yaml"
    ros.write_text("image_width: 640\nimage_height: 480\ncamera_name: cam\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
                   "  data: [500, 0, 320, 0, 500, 240, 0, 0, 1]\ndistortion_model: plumb_bob\n"
                   "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, 0, 0, 0, 0]\n")
    r = load_calibration(ros)
    assert r.K[0, 0] == 500 and r.distortion is not None and r.distortion[0] == 0.1
    bad = tmp_path / "bad.yaml"
    bad.write_text("just: [a list\n")
    with pytest.raises(UserError, match=about(bad, "unreadable calibration")):
        load_calibration(bad)
    nok = tmp_path / "nok.yaml"
    nok.write_text("image_width: 640\n")
    with pytest.raises(UserError, match=about(nok, "calibration needs camera_matrix")):
        load_calibration(nok)


def test_ros2_bag_from_rosbags(tmp_path):
    """A ROS 2 bag in MCAP written by an independent writer (rosbags) is read, with ground truth."""
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    Image = ts.types["sensor_msgs/msg/Image"]
    CameraInfo = ts.types["sensor_msgs/msg/CameraInfo"]
    PoseStamped = ts.types["geometry_msgs/msg/PoseStamped"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    RoI = ts.types["sensor_msgs/msg/RegionOfInterest"]
    geo = ts.types
    bag = tmp_path / "bag"
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        ci = w.add_connection("/cam/info", CameraInfo.__msgtype__, typestore=ts)
        im = w.add_connection("/cam/image_raw", Image.__msgtype__, typestore=ts)
        ps = w.add_connection("/object/pose", PoseStamped.__msgtype__, typestore=ts)
        for i in range(3):
            ns = 1_000_000_000 + i * 33_000_000
            hdr = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="cam")
            info = CameraInfo(header=hdr, height=24, width=32, distortion_model="plumb_bob", d=np.zeros(5),
                              k=np.array([30.0, 0, 15.5, 0, 30, 11.5, 0, 0, 1]), r=np.eye(3).ravel(),
                              p=np.zeros(12), binning_x=0, binning_y=0,
                              roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
            w.write(ci, ns, ts.serialize_cdr(info, CameraInfo.__msgtype__))
            img = np.full((24, 32, 3), 10 * i, np.uint8)
            img[0, 0] = (255, 0, 0)
            msg = Image(header=hdr, height=24, width=32, encoding="rgb8", is_bigendian=0, step=96, data=img.ravel())
            w.write(im, ns, ts.serialize_cdr(msg, Image.__msgtype__))
            pose = geo["geometry_msgs/msg/Pose"](position=geo["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=1.0 + i),
                                                  orientation=geo["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
            w.write(ps, ns, ts.serialize_cdr(PoseStamped(header=hdr, pose=pose), PoseStamped.__msgtype__))
    files = list(bag.glob("*.mcap"))
    assert files
    src = McapSource(files[0])
    frames = list(src)
    assert len(frames) == 3 and src.object_name is None
    assert frames[2].image[0, 0].tolist() == [255, 0, 0] and frames[2].image[1, 1, 0] == 20
    assert frames[0].camera.K[0, 0] == 30.0
    assert np.isclose(frames[2].gt.t[2], 3.0)
    with pytest.raises(UserError, match=about(files[0], "no image topic '/nope'")):
        McapSource(files[0], image_topic="/nope")


def test_rerun_mcap_check_and_convert(tiny_rec, tmp_path):
    exe = str(__import__("pathlib").Path(sys.executable).parent / "rerun")
    chk = subprocess.run([exe, "mcap", "check", str(tiny_rec)], capture_output=True, text=True, timeout=120)
    assert chk.returncode == 0, chk.stderr
    out = tmp_path / "conv.rrd"
    conv = subprocess.run([exe, "mcap", "convert", str(tiny_rec), "-o", str(out)], capture_output=True, text=True,
                          timeout=120)
    assert conv.returncode == 0, conv.stderr
    assert out.stat().st_size > 10_000
    from conftest import rerun_verify

    assert rerun_verify(out).returncode == 0


def test_ctrl_c_leaves_a_valid_finished_file(tmp_path):
    p = tmp_path / "cut.mcap"
    with pytest.raises(KeyboardInterrupt):
        with RecordingWriter(p, {"object": "chair"}) as w:
            w.calibration(Camera.from_fov(64, 48), 0)
            for i in range(5):
                w.image(np.full((48, 64, 3), i, np.uint8), 10 + i)
            raise KeyboardInterrupt
    src = McapSource(p)
    assert not src.truncated and len(list(src)) == 5


def test_nan_calibration_is_a_clear_error(tmp_path):
    p = tmp_path / "nan.mcap"
    cam = Camera(np.array([[np.nan, 0, 32], [0, 50, 24], [0, 0, 1]]), 64, 48)
    with RecordingWriter(p) as w:
        w.calibration(cam, 0)
        w.image(np.zeros((48, 64, 3), np.uint8), 1)
    with pytest.raises(UserError, match=about(p, "corrupt foxglove.CameraCalibration")):
        McapSource(p)
