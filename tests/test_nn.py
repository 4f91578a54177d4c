"""Networks, training, export (these need torch: the dev extra installs it)."""

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import ROOT  # noqa: E402

from oovpipe.errors import UserError  # noqa: E402
from oovpipe.nn.configs import CONFIGS  # noqa: E402
from oovpipe.nn.hourglass import StackedHourglass  # noqa: E402
from oovpipe.nn.renet import ReNetHeatmaps, ReNetLayer  # noqa: E402


def conv_bn(cin, cout):
    return 9 * cin * cout + 2 * cout


def gru(inp, h):  # one direction: W_ih, W_hh, b_ih, b_hh for 3 gates
    return 3 * (h * inp + h * h + 2 * h)


def test_paper_config_matches_table_1():
    net = ReNetHeatmaps(10, CONFIGS["paper"]).eval()
    convs = [m for m in net.encoder.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [64, 128, 256, 512]
    assert all(c.kernel_size == (3, 3) for c in convs)
    assert sum(isinstance(m, torch.nn.MaxPool2d) for m in net.encoder.modules()) == 4
    drop_enc = [i for i, b in enumerate(net.encoder) if any(isinstance(m, torch.nn.Dropout2d) for m in b)]
    assert drop_enc == [2, 3]
    layers = [m for m in net.renet if isinstance(m, ReNetLayer)]
    assert [lay.horizontal for lay in layers] == [True, False, True, False]
    assert all(lay.gru.hidden_size == 256 and lay.gru.bidirectional for lay in layers)
    dconvs = [m for m in net.decoder.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in dconvs] == [512, 256, 128, 64]
    assert dconvs[0].in_channels == 512 + 512  # ReNet output (2 x 256) concatenated with the encoder's 512
    drop_dec = [i for i, b in enumerate(net.decoder) if any(isinstance(m, torch.nn.Dropout2d) for m in b)]
    assert drop_dec == [0, 1]
    assert net.head.kernel_size == (1, 1) and net.head.out_channels == 10
    expected = (conv_bn(3, 64) + conv_bn(64, 128) + conv_bn(128, 256) + conv_bn(256, 512)
                + 2 * gru(512, 256) + 2 * gru(512, 256) + 2 * gru(512, 256) + 2 * gru(512, 256)
                + conv_bn(1024, 512) + conv_bn(512, 256) + conv_bn(256, 128) + conv_bn(128, 64)
                + 64 * 10 + 10)
    assert sum(p.numel() for p in net.parameters()) == expected
    with torch.no_grad():
        y = net(torch.rand(1, 3, 256, 256))
    assert y.shape == (1, 10, 256, 256) and 0 < y.min() and y.max() < 1


def test_lite_and_hourglass_shapes():
    r = ReNetHeatmaps(4, CONFIGS["lite"]).eval()
    h = StackedHourglass(4, CONFIGS["lite"]).eval()
    x = torch.rand(2, 3, 128, 128)
    with torch.no_grad():
        assert r(x).shape == h(x).shape == (2, 4, 128, 128)
    h.train()
    outs = h(x)
    assert isinstance(outs, list) and len(outs) == 2  # intermediate supervision
    pr, ph = (sum(p.numel() for p in m.parameters()) for m in (r, h))
    assert 0.7 < ph / pr < 1.5  # sized to compare fairly


def test_train_resume_export_and_onnx_matches_torch(tmp_path):
    from oovpipe.heatmaps.onnx import OnnxHeatmapper
    from oovpipe.heatmaps.torch import TorchHeatmapper
    from oovpipe.nn.export import export
    from oovpipe.nn.train import TrainConfig, build_model, load_checkpoint, train
    from oovpipe.objects import load_object

    cfg = TrainConfig(config="tiny", steps=4, batch=2, full_views=10, val_views=4, val_every=2, threads=1)
    ck = tmp_path / "c.pt"
    train(TrainConfig(**{**cfg.__dict__, "steps": 4}), ck, resume=False, picture=tmp_path / "batch.png")
    assert (tmp_path / "batch.png").stat().st_size > 1000
    first = load_checkpoint(ck)
    assert first["step"] == 4 and len(first["history"]) == 2
    # resuming a finished run trains no more; the same config is required
    train(cfg, ck, resume=True)
    assert load_checkpoint(ck)["step"] == 4
    with pytest.raises(UserError, match="another config"):
        train(TrainConfig(**{**cfg.__dict__, "lr": 1e-4}), ck, resume=True)
    with pytest.raises(UserError, match="--visible 0.8 0.2"):
        train(TrainConfig(**{**cfg.__dict__, "visible": (0.8, 0.2)}), tmp_path / "v.pt", resume=False)
    # weights carry over to an object with another number of points, all but the output layer; the
    # chair's first layer is marked (shifted by 0.25, where neither a fresh start of the same seed
    # nor a few steps of lr 2e-3 put it), so that only an init from it lands there
    w = "encoder.0.0.weight"
    chw = {**first["model"], w: first["model"][w] + 0.25}
    marked_ck = tmp_path / "c-marked.pt"
    torch.save({**first, "model": chw}, marked_ck)
    kb = tmp_path / "kb.pt"
    train(TrainConfig(**{**cfg.__dict__, "object": "keyboard", "steps": 1, "val_every": 1, "init_from": str(marked_ck)}),
          kb, resume=False)
    kbw = load_checkpoint(kb)["model"]
    # its provenance: both runs, the first one's file by hash, 4 + 1 steps in all
    from oovpipe.nn.provenance import file_sha256, read

    kb_onnx = tmp_path / "kb.onnx"
    export(kb, kb_onnx, recipe="train-kb")
    prov = read(OnnxHeatmapper(kb_onnx, threads=1).metadata)
    assert (prov["total_steps"], prov["runs"], prov["recipe"]) == (5, 2, "train-kb")
    assert prov["init_from"] == "c-marked.pt" and prov["init_sha256"] == file_sha256(marked_ck)
    assert [r["steps"] for r in prov["history"]] == [4, 1] and [r["object"] for r in prov["history"]] == ["chair", "keyboard"]
    n_kb = len(load_object("keyboard").keypoints)
    assert kbw["head.weight"].shape[0] == n_kb != 10 and chw["head.weight"].shape[0] == 10
    assert (kbw[w] - chw[w]).abs().max() <= cfg.lr                # one step from the chair's (marked) weights
    fresh = build_model("renet", "tiny", n_kb).state_dict()[w]
    assert (fresh - chw[w]).abs().max() > 0.1                     # which a fresh start is not near
    # ... and to an object with a point added: the output rows of the points both name carry over
    text = (ROOT / "oovpipe" / "objects" / "data" / "chair.toml").read_text()
    text = text.replace('"back_tl", "back_tr"]', '"back_tl", "seat_f", "back_tr"]')
    text = text.replace("[-0.23, 0.23, 0.92], [0.23, 0.23, 0.92]]", "[-0.23, 0.23, 0.92], [0.0, -0.23, 0.46], [0.23, 0.23, 0.92]]")
    (tmp_path / "chair11.toml").write_text(text)
    marked = dict(first)
    chair_head = first["model"]["head.weight"]
    marked["model"] = {**first["model"],
                       "head.weight": torch.arange(1.0, 11.0).reshape(10, 1, 1, 1).expand_as(chair_head).clone()}
    torch.save(marked, tmp_path / "marked.pt")   # row j of the chair's output layer holds j + 1
    c11 = tmp_path / "c11.pt"
    train(TrainConfig(**{**cfg.__dict__, "object": str(tmp_path / "chair11.toml"), "steps": 1, "val_every": 1,
                         "init_from": str(tmp_path / "marked.pt")}), c11, resume=False)
    head = load_checkpoint(c11)["model"]["head.weight"]
    assert head.shape[0] == 11
    rows = head.flatten(1).mean(1)
    want = torch.tensor([1.0, 2, 3, 4, 5, 6, 7, 8, 9, 0, 10])       # seat_f (row 9) is new, back_tr moved to row 10
    assert (rows - want)[[0, 1, 2, 3, 4, 5, 6, 7, 8, 10]].abs().max() < 1e-2 and rows[9].abs() < 1
    onnx_path = tmp_path / "m.onnx"
    info = export(ck, onnx_path)
    assert info["max_abs_diff"] < 1e-4
    o, t = OnnxHeatmapper(onnx_path, threads=1), TorchHeatmapper(ck)
    assert (o.object_name, o.s, o.N, o.M, o.arch) == ("chair", 0.5, 64, 64, "renet")
    assert o.keypoint_names == t.keypoint_names and len(o.keypoint_names) == 10
    assert json.loads(o.metadata["keypoint_names"])[0] == "foot_fl" and o.metadata["steps"] == "4"
    x = np.random.default_rng(0).random((3, 3, 64, 64), dtype=np.float32)
    assert np.abs(o.run(x) - t.run(x)).max() < 1e-4


def test_init_from_carries_the_hourglass_keypoint_columns_by_name(tmp_path):
    """The hourglass takes its heatmaps back in (merge_h: one input column per keypoint): those
    columns, like the heads' output rows, move with their keypoint's name to a new object."""
    from oovpipe.nn.train import _init_weights, build_model

    names10 = tuple(f"p{j}" for j in range(10))
    names11 = names10[:9] + ("new",) + names10[9:]
    old = build_model("hourglass", "tiny", 10).state_dict()
    marks = torch.arange(1.0, 11.0)
    for k, v in old.items():
        if k.startswith("merge_h.") and k.endswith(".weight"):    # (c, 10, 1, 1): column j holds j + 1
            old[k] = marks.reshape(1, 10, 1, 1).expand_as(v).clone()
        if k.startswith("heads.") and k.endswith(".weight"):      # (10, c, 1, 1): row j holds j + 1
            old[k] = marks.reshape(10, 1, 1, 1).expand_as(v).clone()
    torch.save({"model": old, "keypoint_names": list(names10)}, tmp_path / "hg10.pt")
    new = build_model("hourglass", "tiny", 11)
    _init_weights(new, tmp_path / "hg10.pt", names11)
    got = new.state_dict()
    want = torch.tensor([1.0, 2, 3, 4, 5, 6, 7, 8, 9, 0, 10])        # "new" at 9, p9 moved to 10
    kept = [0, 1, 2, 3, 4, 5, 6, 7, 8, 10]
    for k in got:
        if k.endswith(".weight") and k.startswith(("merge_h.", "heads.")):
            axis = 1 if k.startswith("merge_h.") else 0
            per_point = got[k].transpose(0, axis).flatten(1).mean(1)
            assert per_point.shape == (11,), k
            assert (per_point - want)[kept].abs().max() < 1e-6 and per_point[9].abs() < 1, k


def test_model_for_another_object_is_a_clear_error(tiny_model):
    from oovpipe.heatmaps.onnx import OnnxHeatmapper
    from oovpipe.objects import load_object

    m = OnnxHeatmapper(tiny_model, threads=1)
    m.check_object(load_object("chair"))
    with pytest.raises(UserError, match="pick a screen model"):
        m.check_object(load_object("screen"))


def test_coco_training_data(tmp_path):
    """COCO keypoints JSON + image folder: the real-image path gives the same batches."""
    import cv2

    from oovpipe.nn.dataset import coco_full_views, make_batch
    from oovpipe.objects import load_object

    obj = load_object("keyboard")
    img = np.full((200, 300, 3), 90, np.uint8)
    cv2.rectangle(img, (60, 70), (240, 130), (220, 220, 220), -1)
    cv2.imwrite(str(tmp_path / "kb.png"), img)
    # the labels: the keyboard's points seen from above, its top (x -0.22..0.22, y -0.07..0.07) on the rectangle
    xy = obj.keypoints[:, :2]
    px = np.stack([150 + xy[:, 0] / 0.22 * 90, 100 - xy[:, 1] / 0.07 * 30], 1)
    labels = [v for u, w in px.round().astype(int).tolist() for v in (u, w, 2)]
    coco = {"images": [{"id": 1, "file_name": "kb.png", "width": 300, "height": 200}],
            "categories": [{"id": 1, "name": "keyboard", "keypoints": list(obj.keypoint_names)}],
            "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "keypoints": labels}]}
    (tmp_path / "coco.json").write_text(json.dumps(coco))
    views = coco_full_views(obj, tmp_path / "coco.json")
    assert len(views) == 1
    b = make_batch(views, np.array([0, 0]), np.random.default_rng(0), 0.5, 64, 64, 2.0)
    n = len(obj.keypoints)
    assert b.images.shape == (2, 3, 64, 64) and b.heatmaps.shape == (2, n, 64, 64)
    # --visible LO HI: the crops keep that share of the keypoints in view
    close = make_batch(views, np.zeros(12, int), np.random.default_rng(0), 0.5, 64, 64, 2.0, visible=(0.3, 0.45))
    assert close.visible_fraction.max() <= 0.6 and close.visible_fraction.mean() < 0.5, close.visible_fraction
    coco["categories"][0]["keypoints"] = [f"p{j}" for j in range(n)]
    (tmp_path / "bad.json").write_text(json.dumps(coco))
    with pytest.raises(UserError, match="do not match"):
        coco_full_views(obj, tmp_path / "bad.json")


def test_full_view_keeps_a_small_object_at_the_photos_resolution():
    """A small object's full view is a FULL_SIZE square of the photo around it at scale 1 (its
    close-ups as sharp as the photo); a large one, or one partly out of view, is scaled down as the
    whole photo was."""
    from oovpipe.nn.dataset import full_view_affine
    from oovpipe.synth.views import FULL_SIZE

    small = np.array([[560.0, 420], [620, 420], [620, 470], [560, 470]])   # near a 640 x 480 photo's corner
    A = full_view_affine(small, 480, 640)
    assert np.allclose(A[:, :2], np.eye(2))
    mapped = small @ A[:, :2].T + A[:, 2]
    assert (mapped >= 0).all() and (mapped < FULL_SIZE).all()   # kept inside, the square moved onto the photo
    assert np.allclose(-A[:, 2] + [0, 0], [640 - FULL_SIZE, 480 - FULL_SIZE])
    big = np.array([[100.0, 50], [500, 50], [500, 400], [100, 400]])
    whole = np.array([[FULL_SIZE / 640, 0, 0], [0, FULL_SIZE / 640, (FULL_SIZE - 480 * FULL_SIZE / 640) / 2]])
    assert np.allclose(full_view_affine(big, 480, 640), whole)
    assert np.allclose(full_view_affine(small + [0, 20], 480, 640), whole)   # a point below the photo


def test_camera_turn_matches_a_render_from_the_turned_camera_and_needs_the_photos_camera(tmp_path):
    """``rotate``: the full view warped by K R K^-1 is the render from the camera turned by R (mask and
    keypoints), make_view maps image and labels through the same homography, and photos need their
    calibration (undistorted by it, sized as it says)."""
    from oovpipe.geometry import Camera, Pose, project
    from oovpipe.io.calibration import save_calibration
    from oovpipe.nn.dataset import coco_full_views
    from oovpipe.nn.train import TrainConfig, train
    from oovpipe.objects import load_object
    from oovpipe.raster import rasterise
    from oovpipe.synth.views import apply_homography, full_view_camera, make_view, random_rotation, render_full_views

    obj = load_object("cube")
    full = render_full_views(obj, 1, seed=2)[0]
    cam = full_view_camera()
    rng = np.random.default_rng(5)
    angles = []
    for _ in range(3):
        H = random_rotation(full.K, full.keypoints, rng, 20.0)
        R = np.linalg.inv(cam.K) @ H @ cam.K
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
        angles.append(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
        turned = Pose(R @ full.pose.R, R @ full.pose.t)
        assert np.allclose(apply_homography(H, full.keypoints), project(cam, turned, obj.keypoints), atol=1e-6)
        face = rasterise(obj.mesh, cam, turned)[0] >= 0
        warped = cv2.warpPerspective(full.alpha, H, (cam.width, cam.height)) > 127
        assert (face & warped).sum() / (face | warped).sum() > 0.95
    assert 0 < max(angles) <= 20 and np.ptp(angles) > 0
    v = make_view([full], 0, 128, np.random.default_rng(1), "train", target_vis=0.8, jitter=False, rotate=20.0)
    assert v.A.shape == (3, 3) and np.allclose(v.keypoints, apply_homography(v.A, full.keypoints), atol=1e-6)
    # photos: their calibration undistorts them and gives each full view its K; a photo of another size is refused
    coco = _coco(tmp_path, "kb.json", 2)
    K = np.array([[250.0, 0, 150], [0, 250, 100], [0, 0, 1]])
    save_calibration(Camera(K, 300, 200, np.array([-0.2, 0.05, 0, 0, 0])), tmp_path / "cal.yaml")
    save_calibration(Camera(K, 640, 480), tmp_path / "other.yaml")
    kb = load_object("keyboard")
    raw, und = coco_full_views(kb, coco)[0], coco_full_views(kb, coco, str(tmp_path / "cal.yaml"))[0]
    assert raw.K is None and und.K is not None and not np.allclose(raw.keypoints, und.keypoints, atol=0.5)
    with pytest.raises(UserError, match="300 x 200 px"):
        coco_full_views(kb, coco, str(tmp_path / "other.yaml"))
    with pytest.raises(UserError, match="--calib"):
        train(TrainConfig(object="keyboard", config="tiny", data=str(coco), steps=1, rotate=10.0), tmp_path / "r.pt")
    assert not (tmp_path / "r.pt").exists()
    train(TrainConfig(object="keyboard", config="tiny", data=str(coco), val_data=str(coco), steps=1, batch=2, val_views=2,
                      val_every=1, threads=1, rotate=10.0, calib=str(tmp_path / "cal.yaml")), tmp_path / "r.pt")
    assert (tmp_path / "r.pt").exists()


def test_samples_turn_in_the_image_by_up_to_turn_degrees():
    """``turn``: the similarity's turn is drawn from +-turn (30 by default), so a wider one reaches rolls
    the default never gives."""
    from oovpipe.synth.views import FullView, sample_affine

    kp = np.array([[100.0, 110.0], [220.0, 120.0], [150.0, 230.0]])
    full = FullView(np.zeros((320, 320, 3), np.uint8), np.full((320, 320), 255, np.uint8), kp, None)

    def angles(**kw):
        rng = np.random.default_rng(0)
        return np.abs([np.degrees(np.arctan2(A[1, 0], A[0, 0])) for A, _ in (sample_affine(full, 128, rng, **kw)
                                                                               for _ in range(200))])
    default = angles()
    assert default.max() <= 30.0 + 1e-9 and default.max() > 25
    wide = angles(turn=90.0)
    assert wide.max() <= 90.0 + 1e-9 and (wide > 45).mean() > 0.3


def _coco(tmp_path, name, count):
    """A COCO file of ``count`` copies of one drawn keyboard, every keypoint labelled."""
    import cv2

    from oovpipe.objects import load_object

    obj = load_object("keyboard")
    img = np.full((200, 300, 3), 90, np.uint8)
    cv2.rectangle(img, (60, 70), (240, 130), (220, 220, 220), -1)
    cv2.imwrite(str(tmp_path / "kb.png"), img)
    xy = obj.keypoints[:, :2]
    px = np.stack([150 + xy[:, 0] / 0.22 * 90, 100 - xy[:, 1] / 0.07 * 30], 1)
    labels = [v for u, w in px.round().astype(int).tolist() for v in (u, w, 2)]
    coco = {"images": [{"id": i, "file_name": "kb.png", "width": 300, "height": 200} for i in range(count)],
            "categories": [{"id": 1, "name": "keyboard", "keypoints": list(obj.keypoint_names)}],
            "annotations": [{"id": i, "image_id": i, "category_id": 1, "keypoints": labels} for i in range(count)]}
    (tmp_path / name).write_text(json.dumps(coco))
    return tmp_path / name


def test_labelled_photos_mixed_with_renders_and_validated_on_others(tmp_path):
    """``val_data``: every view of ``data`` trains and the other file validates; ``mix_synth``: that
    share of each batch is drawn from renders, the rest from the photos; asked of renders, refused."""
    from oovpipe.errors import UserError
    from oovpipe.nn.train import TrainConfig, draw, train, training_views
    from oovpipe.objects import load_object

    obj = load_object("keyboard")
    cfg = TrainConfig(object="keyboard", config="tiny", data=str(_coco(tmp_path, "train.json", 5)),
                      val_data=str(_coco(tmp_path, "val.json", 3)), mix_synth=0.5, full_views=10, batch=400,
                      steps=1, val_views=4, val_every=1, threads=1)
    full, pools, val = training_views(obj, cfg)
    assert len(val) == 3 and len(full) == 5 + 10
    assert list(pools[0]) == [0, 1, 2, 3, 4] and set(pools[1]) <= set(range(5, 15)) and len(pools[1]) == 8
    idx = draw(pools, cfg, np.random.default_rng(0))
    share = (idx >= 5).mean()
    assert len(idx) == 400 and 0.4 < share < 0.6
    alone = training_views(obj, TrainConfig(**{**cfg.__dict__, "mix_synth": 0.0, "val_data": None}))
    assert len(alone[0]) == 5 and len(alone[1]) == 1 and len(alone[2]) == 1   # the 80/20 split of 5
    train(TrainConfig(**{**cfg.__dict__, "batch": 2}), tmp_path / "m.pt", resume=False)
    with pytest.raises(UserError, match="mix-synth"):
        training_views(obj, TrainConfig(object="keyboard", mix_synth=0.5, full_views=10))


@pytest.mark.slow
def test_torchrun_ddp_two_processes(tmp_path):
    """The same train command under torchrun (DDP, gloo on the CPU) for a few steps; --standalone
    rendezvous on a free port of its own, so that two test runs (or a training) side by side do not
    collide on a fixed one."""
    exe = os.path.join(os.path.dirname(sys.executable), "torchrun")
    out = tmp_path / "ddp.pt"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([exe, "--standalone", "--nproc-per-node", "2", "-m", "oovpipe", "train", "chair",
                        "--config", "tiny", "--steps", "3", "--batch", "2", "--full-views", "10", "--val-every", "3",
                        "--threads", "1", "--out", str(out)], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    from oovpipe.nn.train import load_checkpoint

    assert load_checkpoint(out)["step"] == 3


def test_training_is_seeded_and_reproducible(tmp_path):
    from oovpipe.nn.train import TrainConfig, load_checkpoint, train

    cfg = TrainConfig(config="tiny", steps=2, batch=2, full_views=10, val_views=4, val_every=2, threads=1)
    train(cfg, tmp_path / "a.pt", resume=False)
    train(cfg, tmp_path / "b.pt", resume=False)
    train(TrainConfig(**{**cfg.__dict__, "seed": 1}), tmp_path / "c.pt", resume=False)
    a, b, c = (load_checkpoint(tmp_path / f"{k}.pt")["model"] for k in "abc")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_bf16_and_fp32_training_and_a_bad_precision(tmp_path, monkeypatch):
    """bf16 (autocast; what ``auto`` picks on CPUs with AVX512-BF16 / AMX) keeps fp32 weights, gives
    the fp32 step's loss and gradients within bf16's precision, and its checkpoint exports to ONNX
    matching torch; ``auto`` follows the hardware."""
    import copy

    from oovpipe.nn.export import export
    from oovpipe.nn.train import TrainConfig, build_model, load_checkpoint, resolve_precision, train, train_step

    cfg = TrainConfig(config="tiny", steps=1, batch=2, full_views=10, val_views=4, val_every=1, threads=1, lr=1e-3)
    for p in ("fp32", "bf16"):
        train(TrainConfig(**{**cfg.__dict__, "precision": p}), tmp_path / f"{p}.pt", resume=False)
    a, b = (load_checkpoint(tmp_path / f"{p}.pt") for p in ("fp32", "bf16"))
    assert [h["precision"] for h in a["history"] + b["history"]] == ["fp32", "bf16"]
    assert all(v.dtype != torch.bfloat16 for v in b["model"].values())  # master weights stay fp32
    w = "encoder.0.0.weight"
    assert not torch.equal(a["model"][w], b["model"][w])  # bf16 really ran
    assert export(tmp_path / "bf16.pt", tmp_path / "m.onnx")["max_abs_diff"] < 1e-4

    # one step's gradients, bf16 against fp32, from the same weights, batch and dropout masks (plain
    # SGD with lr 1 moves each weight by its gradient; Adam's first step moves every weight by about
    # lr whatever its gradient is, so the weights after it cannot tell)
    torch.manual_seed(0)
    net = build_model("renet", "tiny", 10).train()
    rng = np.random.default_rng(0)
    x = torch.from_numpy(rng.random((2, 3, 64, 64), dtype=np.float32))
    yy, xx = np.mgrid[0:64, 0:64]
    centres = rng.uniform(8, 56, (2, 10, 2))
    y = torch.from_numpy(np.exp(-((xx - centres[..., :1, None]) ** 2 + (yy - centres[..., 1:, None]) ** 2) / 8.0)
                         .astype(np.float32))
    grads, losses = {}, {}
    for bf16 in (False, True):
        m = copy.deepcopy(net)
        before = [q.detach().clone() for q in m.parameters()]
        torch.manual_seed(1)
        losses[bf16] = train_step(m, torch.optim.SGD(m.parameters(), lr=1.0), x, y, bf16, cfg.pos_weight).item()
        grads[bf16] = torch.cat([(q0 - q.detach()).flatten() for q0, q in zip(before, m.parameters())])
    g32, g16 = grads[False], grads[True]
    assert g32.norm() > 0 and abs(losses[True] - losses[False]) < 0.02 * losses[False], losses
    rel = float((g16 - g32).norm() / g32.norm())
    assert rel < 0.25, rel    # measured: 0.10; the fp32 step on another batch 0.93, other dropout masks 0.75
    assert float(torch.nn.functional.cosine_similarity(g16, g32, dim=0)) > 0.97

    cpu = torch.device("cpu")
    assert resolve_precision("fp32", cpu) == "fp32" and resolve_precision("bf16", cpu) == "bf16"
    for avx512_bf16, amx, want in ((False, False, "fp32"), (True, False, "bf16"), (False, True, "bf16")):
        monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda v=avx512_bf16: v)
        monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda v=amx: v)
        assert resolve_precision("auto", cpu) == want, (avx512_bf16, amx)
    for native, want in ((True, "bf16"), (False, "fp32")):
        monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda v=native: v)
        assert resolve_precision("auto", torch.device("cuda")) == want
    with pytest.raises(UserError, match="unknown precision 'fp16'"):
        resolve_precision("fp16", cpu)


def test_init_from_a_shipped_onnx_goes_on_from_its_weights(tiny_model, tiny_checkpoint, tmp_path):
    """A ReNet .onnx (whose checkpoint is gone) starts a training: its folded BatchNorms and
    reordered GRU gates read back into torch give its heatmaps, in training mode too, and the new
    model's provenance goes on from the runs in its metadata."""
    import onnx

    from oovpipe.heatmaps.onnx import OnnxHeatmapper
    from oovpipe.heatmaps.torch import TorchHeatmapper
    from oovpipe.nn.from_onnx import renet_from_onnx
    from oovpipe.nn.provenance import file_sha256, read
    from oovpipe.nn.train import TrainConfig, build_model, load_checkpoint, train

    x = np.random.default_rng(1).random((4, 3, 64, 64), dtype=np.float32)
    model, meta = renet_from_onnx(tiny_model, build_model, x)
    want = OnnxHeatmapper(tiny_model, threads=1).run(x)
    assert np.abs(TorchHeatmapper(tiny_checkpoint).run(x) - want).max() < 1e-4
    with torch.no_grad():
        assert np.abs(model.eval()(torch.from_numpy(x)).numpy() - want).max() < 1e-4
        model.train()
        for m in model.modules():
            if isinstance(m, torch.nn.Dropout2d):
                m.p = 0.0
        assert np.abs(model(torch.from_numpy(x)).numpy() - want).max() < 1e-3   # batch statistics = running ones
    assert meta["object"] == "chair"

    cfg = TrainConfig(config="tiny", steps=1, batch=2, full_views=10, val_views=4, val_every=1, threads=1,
                      lr=1e-9, init_from=str(tiny_model))
    train(cfg, tmp_path / "more.pt", resume=False)
    ckpt = load_checkpoint(tmp_path / "more.pt")
    runs = ckpt["provenance"]
    assert [r["steps"] for r in runs] == [2, 1] and runs[-1]["init_sha256"] == file_sha256(tiny_model)
    assert runs[-1]["init_from"] == "chair_s0.5.onnx" and read(OnnxHeatmapper(tiny_model, threads=1).metadata)["history"] == runs[:1]
    with torch.no_grad():
        again = build_model("renet", "tiny", 10).eval()
        again.load_state_dict(ckpt["model"])
        assert np.abs(again(torch.from_numpy(x)).numpy() - want).max() < 1e-3   # lr 1e-9: the same network

    foreign = tmp_path / "identity.onnx"
    node = onnx.helper.make_node("Identity", ["image"], ["heatmaps"])
    vi = onnx.helper.make_tensor_value_info
    graph = onnx.helper.make_graph([node], "g", [vi("image", onnx.TensorProto.FLOAT, [1])],
                                   [vi("heatmaps", onnx.TensorProto.FLOAT, [1])])
    onnx.save(onnx.helper.make_model(graph), foreign)
    truncated = tmp_path / "half.onnx"
    truncated.write_bytes(tiny_model.read_bytes()[:1000])
    for bad, says in ((foreign, "only from an oovpipe ReNet"), (truncated, "not an ONNX model")):
        with pytest.raises(UserError, match=rf"^{bad}: .*{says}"):
            train(TrainConfig(**{**cfg.__dict__, "init_from": str(bad)}), tmp_path / "bad.pt", resume=False)
        assert not (tmp_path / "bad.pt").exists()


def test_perspective_warp_moves_the_image_with_its_labels_and_only_for_planar_objects(tmp_path):
    """A full view with a bright dot at each keypoint: after a warped sample the dots are where the
    sample's keypoints say (image and labels through the same homography); the cube is refused."""
    from oovpipe.nn.train import TrainConfig, train
    from oovpipe.synth.views import FullView, make_view

    kp = np.array([[100.0, 110.0], [220.0, 120.0], [150.0, 230.0], [200, 200]])
    rgb = np.zeros((320, 320, 3), np.uint8)
    for x, y in kp:
        cv2.circle(rgb, (int(x), int(y)), 2, (255, 255, 255), -1)
    full = FullView(rgb, np.full((320, 320), 255, np.uint8), kp, None)
    rng = np.random.default_rng(3)
    moved = 0.0
    for _ in range(10):
        v = make_view([full], 0, 128, rng, "train", target_vis=1.0, jitter=False, perspective=0.4)
        plain = make_view([full], 0, 128, np.random.default_rng(1), "train", target_vis=1.0, jitter=False)
        gray = v.image.astype(float).sum(2)
        for (x, y), inside in zip(v.keypoints, v.in_image):
            if not inside or min(x, y) < 3 or max(x, y) > 124:
                continue
            patch = gray[int(round(y)) - 3:int(round(y)) + 4, int(round(x)) - 3:int(round(x)) + 4]
            assert patch.max() > 400, (x, y)     # a dot under every label in view
        assert v.A.shape == (3, 3) and plain.A.shape == (2, 3)
        # the warp is not a similarity: the keypoints' distance ratios change
        d = np.linalg.norm(v.keypoints[1:] - v.keypoints[0], axis=1)
        d0 = np.linalg.norm(kp[1:] - kp[0], axis=1)
        moved = max(moved, float(np.ptp(d / d0) / np.mean(d / d0)))
    assert moved > 0.1
    with pytest.raises(UserError, match="not on one plane"):
        train(TrainConfig(object="cube", config="tiny", steps=1, perspective=0.3), tmp_path / "c.pt")
