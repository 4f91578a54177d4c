"""Checkpoint -> ONNX with metadata_props that inference reads (nothing is guessed from names)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import onnx
import torch
from torch import nn

from oovpipe.io.files import whole
from oovpipe.nn import provenance
from oovpipe.nn.configs import CONFIGS
from oovpipe.nn.train import load_checkpoint, model_from_checkpoint


class _Export(nn.Module):
    """Tuple in, tuple out: image [B x 3 x N x N] float in [0, 1] -> heatmaps [B x n x M x M]."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, image):
        return self.model(image)


def export(ckpt_path: Path, out: Path, opset: int = 17, recipe: str | None = None) -> dict:
    """Write ``out`` and check it: onnx.checker, and ONNX Runtime against torch on one batch.
    ``recipe``: the justfile recipe that makes ``out``, kept in its provenance."""
    ckpt = load_checkpoint(ckpt_path)
    model, cfg, obj = model_from_checkpoint(ckpt, ckpt_path)
    N = CONFIGS[cfg.config].N
    wrapper = _Export(model).eval()
    x = torch.rand(2, 3, N, N, generator=torch.Generator().manual_seed(0))
    with whole(out) as tmp:   # a failed or stopped export leaves no half file
        diff, meta = _export_to(tmp, wrapper, x, ckpt, cfg, obj, N, opset, provenance.summary(provenance.runs_of(ckpt, ckpt_path), recipe))
        if diff > 1e-4:
            raise RuntimeError(f"ONNX Runtime and torch disagree by {diff:.2e} on {ckpt_path}")
    return {"path": str(out), "max_abs_diff": diff, **meta}


def _export_to(tmp: Path, wrapper: nn.Module, x, ckpt: dict, cfg, obj, N: int, opset: int, prov: dict) -> tuple[float, dict]:
    """Write the checked ONNX file with its metadata to ``tmp``: (max |ONNX Runtime - torch|, metadata)."""
    with warnings.catch_warnings():
        # torch 2.13: the dynamo exporter needs onnxscript; the TorchScript one handles our GRUs
        warnings.simplefilter("ignore")
        torch.onnx.export(wrapper, (x,), str(tmp), input_names=["image"], output_names=["heatmaps"],
                          dynamic_axes={"image": {0: "batch"}, "heatmaps": {0: "batch"}}, opset_version=opset,
                          dynamo=False)
    m = onnx.load(str(tmp))
    hist = ckpt.get("history") or [{}]
    meta = {"object": obj.name, "keypoint_names": json.dumps(list(obj.keypoint_names)), "s": repr(cfg.s),
            "N": str(N), "M": str(N * cfg.maps), "arch": cfg.arch, "config": cfg.config, "data": cfg.data,
            "steps": str(ckpt["step"]), "sigma": repr(cfg.sigma * N * cfg.maps / 128), "turn": repr(cfg.turn), "decoder": cfg.decoder,
            "validation": json.dumps({k: v for k, v in hist[-1].items() if k.startswith("val_")}),
            "total_steps": str(prov["total_steps"]), "provenance": json.dumps(prov)}
    for k, v in meta.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.checker.check_model(m)
    onnx.save(m, str(tmp))
    import onnxruntime as ort

    sess = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
    diff = float(np.abs(sess.run(None, {"image": x.numpy()})[0] - wrapper(x).detach().numpy()).max())
    return diff, meta
