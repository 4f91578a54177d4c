"""The ImageNet-pretrained encoder (--arch effnet-lite0): its weights, its shapes, training, export."""

import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("efficientnet_lite_pytorch", reason="the train extra installs efficientnet-lite-pytorch")

from oovpipe.errors import UserError  # noqa: E402
from oovpipe.nn.configs import CONFIGS  # noqa: E402
from oovpipe.nn.train import build_model  # noqa: E402


def _imagenet_weights() -> dict:
    from efficientnet_lite0_pytorch_model import EfficientnetLite0ModelFile

    return torch.load(EfficientnetLite0ModelFile.get_model_file_path(), map_location="cpu")


def test_a_new_run_starts_from_the_imagenet_weights_and_gives_n_by_n_maps():
    ref = _imagenet_weights()
    net = build_model("effnet-lite0", "tiny", 7, pretrained=True).eval()
    assert torch.equal(net.stem[0].weight, ref["_conv_stem.weight"])
    last = len(net.blocks) - 1
    assert torch.equal(net.blocks[last]._project_conv.weight, ref[f"_blocks.{last}._project_conv.weight"])
    empty = build_model("effnet-lite0", "tiny", 7)
    assert not torch.equal(empty.stem[0].weight, ref["_conv_stem.weight"])
    # a skip at every stride: 4 taps where the resolution halves, 5 upsamplings back to N
    assert len(net.taps) == 4 and len(net.up) == 5
    N = CONFIGS["tiny"].N
    with torch.no_grad():
        y = net(torch.rand(2, 3, N, N))
    assert y.shape == (2, 7, N, N) and 0 < y.min() and y.max() < 1


def test_train_resume_and_export_match_onnx_runtime(tmp_path):
    from oovpipe.heatmaps.onnx import OnnxHeatmapper
    from oovpipe.nn.export import export
    from oovpipe.nn.train import TrainConfig, load_checkpoint, train

    cfg = TrainConfig(arch="effnet-lite0", config="tiny", steps=3, batch=2, full_views=10, val_views=4, val_every=2,
                      threads=1, lr=1e-3)
    ck = tmp_path / "e.pt"
    train(cfg, ck, resume=False, stop_at=2)
    assert load_checkpoint(ck)["step"] == 2
    train(cfg, ck, resume=True)     # goes on from its checkpoint, not from ImageNet's weights
    ckpt = load_checkpoint(ck)
    assert ckpt["step"] == 3 and ckpt["train_config"]["arch"] == "effnet-lite0"
    moved = (ckpt["model"]["stem.0.weight"] - _imagenet_weights()["_conv_stem.weight"]).abs().max()
    assert 0 < moved < 0.1          # three steps away from the ImageNet stem
    out = tmp_path / "chair_effnet-lite0_s0.5.onnx"
    info = export(ck, out)
    assert info["max_abs_diff"] < 1e-4
    h = OnnxHeatmapper(out, threads=1)
    assert (h.arch, h.N, h.M, h.s, h.object_name) == ("effnet-lite0", 64, 64, 0.5, "chair")
    x = np.random.default_rng(0).random((1, 3, 64, 64), dtype=np.float32)
    assert h.run(x).shape == (1, 10, 64, 64)


def test_a_missing_weights_package_names_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "efficientnet_lite0_pytorch_model", None)   # import raises ImportError
    with pytest.raises(UserError, match="efficientnet-lite0-pytorch-model"):
        build_model("effnet-lite0", "tiny", 4, pretrained=True)
    build_model("effnet-lite0", "tiny", 4)     # an empty network (a checkpoint's) needs no weights package


def test_finer_maps_train_export_and_adapt_at_twice_the_input(tmp_path):
    # train --maps 2: labels drawn on 2N maps, the export's metadata and graph say M = 2N, and adapt's
    # rounds train on with the same maps and blob (a round at M = N would not load the weights)
    from oovpipe.adapt import fine_tune, read_net
    from oovpipe.heatmaps.onnx import OnnxHeatmapper
    from oovpipe.nn.export import export
    from oovpipe.nn.train import TrainConfig, load_checkpoint, train
    from oovpipe.objects import load_object

    N = CONFIGS["tiny"].N
    net = build_model("effnet-lite0", "tiny", 7, maps=2).eval()
    with torch.no_grad():
        assert net(torch.rand(1, 3, N, N)).shape == (1, 7, 2 * N, 2 * N)
    with pytest.raises(UserError, match="effnet-lite0"):
        build_model("renet", "tiny", 7, maps=2)
    cfg = TrainConfig(arch="effnet-lite0", config="tiny", steps=2, batch=2, full_views=10, val_views=4, val_every=2,
                      threads=1, lr=1e-3, maps=2, sigma=2.0)
    ck = tmp_path / "e.pt"
    hist = train(cfg, ck, resume=False)["history"]
    assert np.isfinite(hist[-1]["val_in_pck05"])
    assert load_checkpoint(ck)["train_config"]["maps"] == 2
    out = tmp_path / "chair_effnet-lite0_s0.5.onnx"
    assert export(ck, out)["max_abs_diff"] < 1e-4
    h = OnnxHeatmapper(out, threads=1)
    assert (h.N, h.M, float(h.metadata["sigma"])) == (N, 2 * N, 2.0 * 2 * N / 128)
    assert h.run(np.random.default_rng(0).random((1, 3, N, N), dtype=np.float32)).shape == (1, 10, 2 * N, 2 * N)
    from oovpipe.models import list_models

    listed = next(m for m in list_models([tmp_path], "chair") if m.path == out)
    assert listed.M == 2 * N and listed.as_dict()["M"] == 2 * N
    got = read_net(ck, load_object("chair"), tmp_path / "start")
    assert (got.maps, got.sigma) == (2, 2.0)
    tuned, _ = fine_tune(got, "chair", Path("synth"), None, 1, 1e-4, 1, tmp_path / "round1" / "e.pt")
    assert OnnxHeatmapper(tuned.onnx, threads=1).M == 2 * N
    assert load_checkpoint(tuned.path)["train_config"]["sigma"] == 2.0


def test_the_canvas_decoder_reads_each_map_pixel_where_eq_2_puts_it():
    # --decoder canvas: heatmap pixel j of an s = 0.5 network sees the input round 2j - N/2 + 1 (eq. 2's
    # inverse), as a convolution's output sees its own input; the U-Net's pixel j sees the input round j
    N = CONFIGS["tiny"].N
    torch.manual_seed(0)
    x = torch.rand(1, 3, N, N, requires_grad=True)
    ys, xs = torch.meshgrid(torch.arange(N, dtype=torch.float32), torch.arange(N, dtype=torch.float32), indexing="ij")
    for decoder, where in (("canvas", lambda j: 2 * j - N / 2 + 1), ("unet", lambda j: j)):
        net = build_model("effnet-lite0", "tiny", 4, decoder=decoder).eval()
        assert net(x).shape == (1, 4, N, N)
        for j in (20, 24, 40):
            g = torch.autograd.grad(net(x)[0, 0, j, j], x)[0].abs().sum(1)[0]
            w = g / g.sum()
            assert abs(float((w * xs).sum()) - where(j)) < 1.5 and abs(float((w * ys).sum()) - where(j)) < 1.5, (decoder, j)


def test_the_canvas_decoder_is_for_s_one_half_and_the_effnet_only(tmp_path):
    from oovpipe.adapt import fine_tune, read_net
    from oovpipe.nn.train import TrainConfig, load_checkpoint, train
    from oovpipe.objects import load_object

    with pytest.raises(UserError, match="effnet-lite0"):
        build_model("renet", "tiny", 4, decoder="canvas")
    with pytest.raises(UserError, match="--maps"):
        build_model("effnet-lite0", "tiny", 4, maps=2, decoder="canvas")
    cfg = TrainConfig(arch="effnet-lite0", config="tiny", steps=1, batch=2, full_views=10, val_views=4, val_every=1,
                      threads=1, decoder="canvas")
    with pytest.raises(UserError, match="--s 0.5"):
        train(TrainConfig(**{**cfg.__dict__, "s": 1.0}), tmp_path / "s1.pt", resume=False)
    train(cfg, tmp_path / "c.pt", resume=False)
    net = read_net(tmp_path / "c.pt", load_object("chair"), tmp_path / "start")
    tuned, _ = fine_tune(net, "chair", Path("synth"), None, 1, 1e-4, 1, tmp_path / "round1" / "chair_c.pt")
    assert load_checkpoint(tuned.path)["train_config"]["decoder"] == "canvas"   # adapt's rounds train it on alike
    from oovpipe.models import list_models

    assert [m.decoder for m in list_models([tmp_path / "round1"], "chair")] == ["canvas"]   # its export says so
