"""A plane's tilt flip: seen from afar a plane looks nearly the same tilted either way (IPPE's two
poses), so after the polish the estimate's other tilt, polished too, replaces it when the maps
hold it better."""

from __future__ import annotations

from dataclasses import dataclass

from oovpipe.geometry import Pose
from oovpipe.pose.optimiser import refine
from oovpipe.pose.solvers import other_tilts
from oovpipe.pose.steps import FilterStep


@dataclass(frozen=True)
class TiltFlip(FilterStep):
    name: str = "tilt"

    def __call__(self, filt, ctx, pose: Pose) -> Pose | None:
        if ctx.settled or not ctx.polished:
            return None
        heat, cfg = ctx.heat, filt.cfg.polish
        best, best_score = pose, filt.score(heat, pose)
        for other in other_tilts(filt.camera, filt.obj, pose):
            if (other.apply(filt.obj.keypoints)[:, 2] <= 0).any():
                continue
            other, _ = refine(heat, filt.camera, filt.obj, other, cfg, cfg.track_sigmas)
            sc = filt.score(heat, other)
            if sc > best_score:
                best, best_score = other, sc
        return best   # (``pose`` itself where neither tilt is better)
