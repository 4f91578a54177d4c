"""The estimate from points on the mesh's surface followed from the last frame (``pose/points.py``),
as ViSP's hybrid tracker pairs KLT points with its moving edges: the edge polish then starts from
it, and where the outline leaves a motion free the texture holds it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from oovpipe.estimate import SurfacePoints
from oovpipe.geometry import Pose
from oovpipe.pose.points import follow_points
from oovpipe.pose.steps import FilterStep


@dataclass
class FollowPoints(FilterStep):
    """Follows the last frame's points from the filter's last pose; the frame's image is kept for
    the next frame. On a fresh start (or the first frame) there is nothing to follow."""

    name: str = "points"
    _image: np.ndarray | None = field(default=None, repr=False)   # the last frame's

    def __call__(self, filt, ctx, pose: Pose) -> Pose | None:
        prev_image, self._image = self._image, ctx.frame.image
        if ctx.reinit or ctx.settled or prev_image is None or filt.last is None or prev_image.shape != ctx.frame.image.shape:
            return None
        fit = follow_points(prev_image, ctx.frame.image, filt.camera, filt.obj, filt.last, filt.cfg.point)
        keep = fit.pose is not None and filt.score(ctx.heat, fit.pose) >= filt.cfg.point.keep_score * filt.score(ctx.heat, pose)
        ctx.points = SurfacePoints(np.asarray(fit.followed, np.float32), fit.kept, bool(keep))
        return fit.pose if keep else None
