"""A shipped ReNet model (.onnx) back into torch weights, so that training can go on from it when its
checkpoint is gone. The exporter folded each BatchNorm into the convolution before it and
reordered the GRU gates; this undoes both and checks the result against ONNX Runtime."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from oovpipe.errors import UserError
from oovpipe.nn import provenance
from oovpipe.nn.configs import CONFIGS

# ONNX keeps a GRU's gates as (update z, reset r, new h), torch as (r, z, n)
_GATES_TO_TORCH = (1, 0, 2)


def _read(path: Path):
    import onnx

    try:
        m = onnx.load(str(path))
    except Exception as e:
        raise UserError(f"{path}: not an ONNX model ({type(e).__name__}); give a model exported by 'oovpipe export'") from None
    meta = {p.key: p.value for p in m.metadata_props}
    if meta.get("arch") != "renet" or meta.get("config") not in CONFIGS or "keypoint_names" not in meta:
        raise UserError(f"{path}: training can start only from an oovpipe ReNet .onnx (this one's arch is "
                        f"{meta.get('arch', 'not given')}); give its .pt checkpoint")
    inits = {i.name: onnx.numpy_helper.to_array(i) for i in m.graph.initializer}
    return m, meta, inits


def _gates(a: np.ndarray, hidden: int) -> torch.Tensor:
    """[3h x ...] blocks in ONNX gate order -> torch order."""
    return torch.from_numpy(np.concatenate([a[g * hidden:(g + 1) * hidden] for g in _GATES_TO_TORCH]).copy())


def renet_from_onnx(path: Path, build, images: np.ndarray | None = None) -> tuple[nn.Module, dict]:
    """(the torch ReNet of ``path``, its metadata). ``build(arch, config, n)`` makes the empty
    network. ``images`` ([B x 3 x N x N] in [0, 1]): the batch whose per-channel statistics set each
    BatchNorm's running mean and variance, so that the network computes the same in training mode
    as in eval mode from the first step; without them each BatchNorm is the identity plus a bias."""
    m, meta, inits = _read(path)
    names = json.loads(meta["keypoint_names"])
    model = build("renet", meta["config"], len(names))
    convs = [n for n in m.graph.node if n.op_type == "Conv"]
    grus = [n for n in m.graph.node if n.op_type == "GRU"]
    pairs = [(c, b) for seq in (*model.encoder, *model.decoder) for c, b in zip(seq, list(seq)[1:])
             if isinstance(c, nn.Conv2d) and isinstance(b, nn.BatchNorm2d)]
    layers = [layer.gru for layer in model.renet]
    if len(convs) != len(pairs) + 1 or len(grus) != len(layers):
        raise UserError(f"{path}: its graph does not fit a {meta['config']} ReNet ({len(convs)} convolutions, "
                        f"{len(grus)} GRUs); give its .pt checkpoint")
    with torch.no_grad():
        for node, (conv, bn) in zip(convs, pairs):
            conv.weight.copy_(torch.tensor(inits[node.input[1]]))
            bn.running_mean.zero_()
            bn.running_var.fill_(1.0)
            bn.weight.fill_(float(np.sqrt(1.0 + bn.eps)))
            bn.bias.copy_(torch.tensor(inits[node.input[2]]))
        model.head.weight.copy_(torch.tensor(inits[convs[-1].input[1]]))
        model.head.bias.copy_(torch.tensor(inits[convs[-1].input[2]]))
        for node, gru in zip(grus, layers):
            W, R, B = (inits[node.input[i]] for i in (1, 2, 3))
            h = gru.hidden_size
            for d, suffix in enumerate(("", "_reverse")):
                getattr(gru, f"weight_ih_l0{suffix}").copy_(_gates(W[d], h))
                getattr(gru, f"weight_hh_l0{suffix}").copy_(_gates(R[d], h))
                getattr(gru, f"bias_ih_l0{suffix}").copy_(_gates(B[d, :3 * h], h))
                getattr(gru, f"bias_hh_l0{suffix}").copy_(_gates(B[d, 3 * h:], h))
    model.eval()
    _check(path, m, model, CONFIGS[meta["config"]].N)
    if images is not None:
        _calibrate(model, pairs, images)
    return model, meta


def _check(path: Path, m, model: nn.Module, N: int) -> None:
    """The torch network must give what ONNX Runtime gives on one random batch."""
    import onnxruntime as ort

    x = torch.rand(2, 3, N, N, generator=torch.Generator().manual_seed(0))
    sess = ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
    with torch.no_grad():
        diff = float(np.abs(sess.run(None, {sess.get_inputs()[0].name: x.numpy()})[0] - model(x).numpy()).max())
    if not diff < 1e-4:
        raise UserError(f"{path}: its weights read back into torch give other heatmaps (off by {diff:.1e}); "
                        "give its .pt checkpoint")


def _calibrate(model: nn.Module, pairs, images: np.ndarray) -> None:
    """Each BatchNorm's running statistics from its input on ``images``, its scale and shift so that
    eval mode still computes exactly conv + the exported bias."""
    stats, hooks = {}, []
    for _, bn in pairs:
        def grab(module, inp, out, bn=bn):
            x = inp[0].double()
            stats[bn] = (x.mean((0, 2, 3)), x.var((0, 2, 3), unbiased=False))
        hooks.append(bn.register_forward_hook(grab))
    with torch.no_grad():
        model(torch.from_numpy(np.ascontiguousarray(images, np.float32)))
        for h in hooks:
            h.remove()
        for _, bn in pairs:
            mean, var = stats[bn]
            bn.bias.add_(mean.float())
            bn.running_mean.copy_(mean.float())
            bn.running_var.copy_(var.float())
            bn.weight.copy_(torch.sqrt(var + bn.eps).float())


def checkpoint_like(path: Path, build, images: np.ndarray | None = None) -> dict:
    """What ``--init-from`` reads from a checkpoint (weights, keypoint names, the runs behind them),
    made from an exported ReNet .onnx."""
    model, meta = renet_from_onnx(path, build, images)
    prov = provenance.read(meta)
    runs = list(prov["history"]) if prov else [
        provenance.run_record({"object": meta.get("object", "?"), "arch": "renet", "s": float(meta.get("s", "nan"))},
                              int(meta.get("steps", 0)), None, path)]
    return {"model": model.state_dict(), "keypoint_names": json.loads(meta["keypoint_names"]), "provenance": runs}
