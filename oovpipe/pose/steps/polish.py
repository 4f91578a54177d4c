"""The Newton polish of the particle filter's estimate on the cost images (the optimiser's steps,
``polish.*``): the particles sample the pose space too coarsely for the last pixel."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oovpipe.geometry import Pose, in_image, project_ahead
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.objects import ObjectModel
from oovpipe.pose.optimiser import refine
from oovpipe.pose.solvers import is_planar
from oovpipe.pose.steps import FilterStep

WHEN = ("always", "partial", "never")


def keypoints_span_3d(obj: ObjectModel, ratio: float = 0.1) -> bool:
    """Whether the keypoints are far from coplanar (smallest over largest singular value of the
    centred points above ``ratio``). For four coplanar points (a keyboard's corners) the heatmap
    cost has a flat valley along the target's tilt, the planar pose ambiguity: polishing the
    filter's estimate of a whole one there follows the heatmaps' noise, and the filter's own mean
    is better (``Polish`` with ``partial``). The
    screen's two points on its stand lie close to its display's plane, so it counts as coplanar too."""
    k = obj.keypoints - obj.keypoints.mean(0)
    sv = np.linalg.svd(k, compute_uv=False)
    return bool(len(k) >= 6 and sv[-1] > ratio * sv[0])


def polish_by_shape(obj: ObjectModel) -> str:
    """``always`` where the keypoints span 3D; ``partial`` (only while part of the object is out
    of the frame) where they lie in a plane; ``never`` where they lie only near one (a screen on
    its stand). Of four coplanar points seen whole the cost has a flat valley along the target's
    tilt, the planar pose ambiguity: the filter's own mean is better there."""
    if keypoints_span_3d(obj):
        return "always"
    return "partial" if is_planar(obj.keypoints) else "never"


@dataclass(frozen=True)
class Polish(FilterStep):
    """``when``: ``always``, or ``partial``: only while part of the object is out of the frame
    under the estimate and the maps are s < 1 alone (there they place the points out of view, with
    the edge band; on the in-view s = 1 maps, or with their support, the polish would follow the
    points in view alone). ``unless_edged``: not on a frame whose estimate the edge polish moved
    (the image's edges hold the pose more finely than the heatmaps)."""

    when: str = "always"
    unless_edged: bool = False
    name: str = "polish"

    def now(self, filt, heat: Heatmaps, pose: Pose) -> bool:
        if self.when == "always":
            return True
        if self.when == "never" or heat.s >= 1 or heat.support:
            return False
        uv = project_ahead(filt.camera, pose, filt.obj.keypoints)
        return not in_image(uv, filt.camera.width, filt.camera.height).all()

    def __call__(self, filt, ctx, pose: Pose) -> Pose | None:
        if ctx.settled or (self.unless_edged and ctx.edged) or not self.now(filt, ctx.heat, pose):
            return None
        cfg = filt.cfg
        prior = None
        if cfg.refine_prior > 0:
            sd = np.r_[np.full(3, np.radians(cfg.rot_noise_deg)), np.full(3, cfg.trans_noise)]
            prior = cfg.refine_prior / sd**2
        better, _ = refine(ctx.heat, filt.camera, filt.obj, pose, cfg.polish, cfg.polish.track_sigmas, prior)
        ctx.polished = True
        return better
