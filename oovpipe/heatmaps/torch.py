"""``TorchHeatmapper``: the same call on a training checkpoint (training and export checks only)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from oovpipe.frame import Frame
from oovpipe.heatmaps.base import Heatmaps, input_affine
from oovpipe.heatmaps.onnx import to_input


class TorchHeatmapper:
    def __init__(self, ckpt: str | Path, device: str = "cpu"):
        import torch

        from oovpipe.nn.configs import CONFIGS
        from oovpipe.nn.train import load_checkpoint, model_from_checkpoint

        self.torch = torch
        self.model, cfg, obj = model_from_checkpoint(load_checkpoint(Path(ckpt)), ckpt)
        self.model.to(device)
        self.device = device
        self.s, self.N = cfg.s, CONFIGS[cfg.config].N
        self.keypoint_names = obj.keypoint_names
        self.object_name = obj.name

    def run(self, inputs: np.ndarray) -> np.ndarray:
        with self.torch.no_grad():
            return self.model(self.torch.from_numpy(inputs).to(self.device)).cpu().numpy()

    def __call__(self, frame: Frame, A: np.ndarray | None = None) -> Heatmaps:
        if A is None:
            A = input_affine(frame.camera.width, frame.camera.height, self.N)
        return Heatmaps(self.run(to_input(frame.image, A, self.N)[None])[0], self.s, self.N, A)
