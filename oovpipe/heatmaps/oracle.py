"""``OracleHeatmapper``: the Gaussians a perfect network would output, from the ground truth.
An upper bound for the pose stages, and the way to test them without a trained network."""

from __future__ import annotations

import numpy as np

from oovpipe.errors import UserError
from oovpipe.frame import Frame
from oovpipe.geometry import project
from oovpipe.heatmaps.base import Heatmaps, input_affine
from oovpipe.objects import ObjectModel
from oovpipe.synth.views import gaussian_heatmaps


class OracleHeatmapper:
    def __init__(self, obj: ObjectModel, s: float = 0.5, N: int = 128, sigma: float = 4.0):
        self.obj, self.s, self.N, self.sigma = obj, s, N, sigma
        self.keypoint_names = obj.keypoint_names

    def __call__(self, frame: Frame, A: np.ndarray | None = None) -> Heatmaps:
        if frame.gt is None:
            raise UserError(f"frame {frame.index}: the oracle heatmapper needs ground-truth poses in the recording")
        if A is None:
            A = input_affine(frame.camera.width, frame.camera.height, self.N)
        h = Heatmaps(np.zeros((len(self.obj.keypoints), self.N, self.N), np.float32), self.s, self.N, A)
        pts = h.to_heatmap(project(frame.camera, frame.gt, self.obj.keypoints))
        return Heatmaps(gaussian_heatmaps(pts, self.N, self.sigma), self.s, self.N, A)
